"""The verdict table: one row per primary endpoint of `replication.protocol`, from a measured study.

Per seed, each endpoint is one number (`seed_endpoints`); each row compares two methods paired by
seed, in percent of the control and as an absolute difference, each with a 95 % interval (paired
percentile bootstrap over the 50 seeds; for the balanced maps a crossed bootstrap over seeds and
map seeds), and a p-value from a sign-flip permutation test of the per-seed differences,
Holm-adjusted within the claim's family. The verdict says whether the sign replicates and, where
the paper's number is a value of the measure, whether our interval holds it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from replication.analysis import stats
from replication.protocol import ALPHA, COMPARISONS, ENDPOINTS, FAMILIES, PAPER, Endpoint, Protocol

__all__ = ["final_apc", "greedy_endpoints", "seed_endpoints", "verdict_rows", "verdict_markdown",
           "sign_verdict", "lattice_rows", "summary"]


def final_apc(coverage: pd.DataFrame, mode: str) -> pd.Series:
    """Per seed, the APC in `mode` after its last batch (seed -> APC)."""
    rows = coverage[coverage["mode"] == mode].sort_values(["seed", "episode"], kind="stable")
    return rows.groupby("seed")["apc"].last()


def greedy_endpoints(greedy: pd.DataFrame, protocol: Protocol, episodes: int) -> pd.DataFrame:
    """Per seed: the best checkpoint's fresh greedy return (chosen on the selection episodes,
    scored on the fresh ones, `Protocol.selection_episodes`), the episodes until a checkpoint's
    mean greedy return (all its episodes) reaches `Protocol.solved` (the budget `episodes` when
    none does: a restricted mean; ``solved`` says which), and the mean greedy return of the
    checkpoints within the first `Protocol.early_episodes` episodes."""
    chosen = greedy["eval"] < protocol.selection_episodes
    select = greedy[chosen].groupby(["seed", "episode"])["return"].mean()
    fresh = greedy[~chosen].groupby(["seed", "episode"])["return"].mean()
    if fresh.empty:
        raise ValueError("the greedy table has no fresh episodes (eval >= selection_episodes)")
    every = greedy.groupby(["seed", "episode"])["return"].mean()
    rows = {}
    for seed, curve in every.groupby(level="seed"):
        curve = curve.droplevel("seed")
        best = select.loc[seed].idxmax()  # the first checkpoint of the highest score
        solved = curve.index[curve.to_numpy() >= protocol.solved]
        early = curve[curve.index <= protocol.early_episodes]
        rows[int(seed)] = {"greedy_best": float(fresh.loc[(seed, best)]),
                           "episodes_to_solve": float(solved[0] if len(solved) else episodes),
                           "solved": bool(len(solved)),
                           "greedy_auc": float(early.mean()) if len(early) else np.nan}
    return pd.DataFrame.from_dict(rows, orient="index").rename_axis("seed")


def seed_endpoints(runs: dict, lattice: dict[str, pd.DataFrame],
                   protocol: Protocol) -> dict[str, pd.DataFrame]:
    """method -> one row per seed with every endpoint except the balanced maps' (`ENDPOINTS`
    keys as columns): APC in percent after the last per-batch batch, occupied lattice cells at
    the primary cell side, the last `Protocol.last` training returns' mean, and the greedy
    endpoints. `runs`: method -> `RunTables` with the per-batch pass as coverage."""
    out = {}
    for method, tables in runs.items():
        episodes = tables.episodes.sort_values(["seed", "episode"], kind="stable")
        reward = episodes.groupby("seed")["return"].agg(lambda r: r.iloc[-protocol.last:].mean())
        per_batch = final_apc(tables.coverage, "per-batch")
        frame = pd.DataFrame({"apc_per_batch": 100 * per_batch, "reward": reward,
                              "lattice": lattice[method][protocol.lattice_primary]})
        frame = frame.join(greedy_endpoints(tables.greedy, protocol, protocol.episodes))
        out[method] = frame.rename_axis("seed")
    return out


def sign_verdict(estimate: float, p_holm: float, higher_is_better: bool = True) -> str:
    """Whether the effect's direction is established at `ALPHA` after Holm: "replicates" when the
    treatment is better, "opposite sign" when it is worse, else "not established"."""
    if p_holm >= ALPHA:
        return "sign not established"
    better = estimate > 0 if higher_is_better else estimate < 0
    return "sign replicates" if better else "opposite sign established"


def _row(e: Endpoint, pair: tuple[str, str], t: np.ndarray, c: np.ndarray,
         protocol: Protocol) -> dict[str, Any]:
    """One comparison of one endpoint: `t`, `c` are (maps, seeds), maps = 1 but for balanced."""
    kw = dict(confidence=0.95, resamples=protocol.resamples, seed=protocol.stat_seed)
    percent = stats.crossed_bootstrap(t, c, "percent", **kw)
    difference = stats.crossed_bootstrap(t, c, "difference", **kw)
    test = stats.sign_flip_test(t.mean(axis=0) - c.mean(axis=0), protocol.permutations,
                                protocol.stat_seed)
    return {"claim": e.claim, "endpoint": e.key, "name": e.name, "question": e.question,
            "method": pair[0], "control": pair[1], "unit": e.difference,
            "higher_is_better": e.higher_is_better,
            "paper": PAPER[e.claim] if e.paper and pair == ("coverage", "baseline") else None,
            "estimate": percent["estimate"], "low": percent["low"], "high": percent["high"],
            "interval": percent["interval"], "difference": difference["estimate"],
            "difference_low": difference["low"], "difference_high": difference["high"],
            "treatment_mean": percent["treatment_mean"], "control_mean": percent["control_mean"],
            "seeds": int(t.shape[1]), "maps": int(t.shape[0]), "p": test["p"],
            "test": test["method"]}


def verdict_rows(per_seed: dict[str, pd.DataFrame],
                 balanced: dict[tuple[str, str], dict[str, pd.DataFrame]],
                 protocol: Protocol) -> list[dict[str, Any]]:
    """Every primary endpoint for every comparison of `COMPARISONS`, with its Holm-adjusted p
    (within its claim's family) and its verdict sentences."""
    rows = []
    for e in ENDPOINTS:
        for pair in COMPARISONS:
            if e.key == "apc_balanced":
                maps = balanced[pair]
                t, c = (maps[m].loc[:, list(protocol.seeds)].to_numpy(np.float64) * 100
                        for m in pair)
            else:
                t, c = (per_seed[m].loc[list(protocol.seeds), e.key].to_numpy(np.float64)[None]
                        for m in pair)
            rows.append(_row(e, pair, t, c, protocol))
    for family in FAMILIES:
        members = [r for r in rows if r["claim"] == family]
        for r, p in zip(members, stats.holm([r["p"] for r in members])):
            r["p_holm"] = float(p)
    for r in rows:
        r["sign"] = sign_verdict(r["estimate"], r["p_holm"], r["higher_is_better"])
        r["magnitude"] = (stats.magnitude_verdict(r["low"], r["high"], r["paper"])
                          if r["paper"] is not None else None)
        r["confirmatory"] = protocol.confirmatory
    return rows


def lattice_rows(lattice: dict[str, pd.DataFrame], protocol: Protocol) -> list[dict[str, Any]]:
    """Sensitivity (exploratory): the lattice endpoint at every cell side, coverage vs baseline."""
    rows = []
    for cell in protocol.lattice_cells:
        t, c = (lattice[m].loc[list(protocol.seeds), cell].to_numpy(np.float64)
                for m in ("coverage", "baseline"))
        r = stats.paired_bootstrap(t, c, "percent", resamples=protocol.resamples,
                                   seed=protocol.stat_seed)
        rows.append({"cell side (sd)": cell, "coverage cells": r["treatment_mean"],
                     "baseline cells": r["control_mean"],
                     "increase %": f"{r['estimate']:+.1f} [{r['low']:+.1f}, {r['high']:+.1f}]"})
    return rows


def _p_cell(p: float) -> str:
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}" if p < 0.01 else f"{p:.3f}"


def _interval(r: dict, low: str, high: str, fmt: str, unit: str = "") -> str:
    if r["interval"] == "degenerate":
        return f"{r[low]:{fmt}}{unit} (no interval: every resample equal)"
    return f"[{r[low]:{fmt}}, {r[high]:{fmt}}]"


def _sentence(r: dict) -> str:
    magnitude = f"; the paper's +{r['paper']:.1f} %: {r['magnitude']}" if r["paper"] else ""
    return f"{r['sign']}{magnitude}"


def verdict_markdown(rows: list[dict[str, Any]], note: str) -> str:
    """The verdict table (claim, paper, ours [CI], Holm-adjusted p, verdict), then how it was
    computed and `note`. Rows of a protocol other than `PROTOCOL` are headed as exploratory."""
    head = ("" if all(r["confirmatory"] for r in rows) else
            "**Not the confirmatory protocol** (another scale or settings): exploratory rows, "
            "not a verdict.\n\n")
    lines = ["| claim | endpoint | comparison | paper | ours: increase [95 % CI] | "
             "difference [95 % CI] | p (Holm) | verdict |", "|" + "---|" * 8]
    for r in rows:
        unit = {"percentage points": "pp"}.get(r["unit"], r["unit"])
        lines.append(
            f"| {'+19.5 % APC' if r['claim'] == 'apc' else '+42.3 % reward'} | {r['name']} | "
            f"{r['method']} vs {r['control']} | "
            f"{'+%.1f %%' % r['paper'] if r['paper'] else '—'} | "
            f"{r['estimate']:+.1f} % {_interval(r, 'low', 'high', '+.1f')} | "
            f"{r['difference']:+.3g} {unit} "
            f"{_interval(r, 'difference_low', 'difference_high', '+.3g')} | "
            f"{_p_cell(r['p_holm'])} | {_sentence(r)} |")
    first = rows[0]
    how = (f"Each row: {first['seeds']} seeds per method, paired by seed. Intervals: paired "
           "percentile bootstrap over seeds; the balanced-map rows resample seeds and the "
           f"{max(r['maps'] for r in rows)} map seeds independently (a crossed bootstrap, so "
           "the map-to-map variance is in the interval). p: two-sided sign-flip permutation "
           f"test of the per-seed differences ({first['test']}), Holm-adjusted within each "
           f"claim's family ({sum(r['claim'] == 'apc' for r in rows)} APC rows, "
           f"{sum(r['claim'] == 'reward' for r in rows)} reward rows); a sign is established "
           f"at Holm p < {ALPHA}. Episodes to 475: fewer is better.")
    questions = "\n".join(f"- *{e.name}*: {e.question}" for e in ENDPOINTS)
    return (head + "\n".join(lines) + "\n\n" + how + " " + note
            + "\n\nThe question each endpoint answers:\n\n" + questions + "\n")


def _claim_summary(rows: list[dict], claim: str) -> str:
    paper_rows = [r for r in rows if r["claim"] == claim and r["control"] == "baseline"]
    rrt_rows = [r for r in rows if r["claim"] == claim and r["control"] == "uniform"]
    replicated = [r for r in paper_rows if r["sign"] == "sign replicates"]
    opposite = [r for r in paper_rows if r["sign"] == "opposite sign established"]
    magnitudes = "; ".join(f"{r['name']} {r['estimate']:+.1f} % [{r['low']:+.1f}, "
                           f"{r['high']:+.1f}]: {r['magnitude']}"
                           for r in paper_rows if r["magnitude"])
    rrt = sum(r["sign"] == "sign replicates" for r in rrt_rows)
    text = (f"**{'Claim 1, +19.5 % APC' if claim == 'apc' else 'Claim 2, +42.3 % reward'}**: "
            f"coverage beats the baseline on {len(replicated)} of {len(paper_rows)} endpoints "
            f"(Holm p < {ALPHA})" + (f", and is worse on {len(opposite)}" if opposite else "")
            + (f"; against the paper's number: {magnitudes}" if magnitudes else "")
            + f". Coverage beats uniform starts on {rrt} of {len(rrt_rows)}.")
    return text


def summary(rows: list[dict[str, Any]]) -> str:
    """What the verdict table says, one sentence per claim, written from its rows."""
    seeds = rows[0]["seeds"]
    kind = ("fresh confirmatory seeds" if all(r["confirmatory"] for r in rows)
            else "seeds of a protocol other than the fixed one (exploratory)")
    return (f"On {seeds} {kind} per method: "
            + " ".join(_claim_summary(rows, claim) for claim in FAMILIES) + "\n")
