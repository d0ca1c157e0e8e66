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
from replication.analysis.report import last_returns
from replication.experiment.measure import final_apc
from replication.protocol import ALPHA, COMPARISONS, ENDPOINTS, FAMILIES, PAPER, Endpoint, Protocol

__all__ = ["final_apc", "best_checkpoint", "greedy_endpoints", "seed_endpoints", "verdict_rows", "verdict_markdown",
           "sign_verdict", "row_cells", "lattice_rows", "summary", "plain", "censoring", "NAMES",
           "PAPER_READING"]


def best_checkpoint(greedy: pd.DataFrame, selection_episodes: int) -> pd.Series:
    """Per seed, the fresh greedy return of its best checkpoint: chosen on the first
    `selection_episodes` greedy episodes of each evaluation (the first checkpoint of the highest
    score), scored on the others, so that the maximum over noisy snapshots is not its score."""
    chosen = greedy["eval"] < selection_episodes
    select = greedy[chosen].groupby(["seed", "episode"])["return"].mean()
    fresh = greedy[~chosen].groupby(["seed", "episode"])["return"].mean()
    if fresh.empty:
        raise ValueError("the greedy table has no fresh episodes (eval >= selection_episodes)")
    return pd.Series({int(seed): float(fresh.loc[(seed, select.loc[seed].idxmax())])
                      for seed in select.index.get_level_values("seed").unique()},
                     name="greedy_best").rename_axis("seed")


def greedy_endpoints(greedy: pd.DataFrame, protocol: Protocol, episodes: int) -> pd.DataFrame:
    """Per seed: the best checkpoint's fresh greedy return (chosen on the selection episodes,
    scored on the fresh ones, `Protocol.selection_episodes`), the episodes until a checkpoint's
    mean greedy return (all its episodes) reaches `Protocol.solved` (the budget `episodes` when
    none does: a restricted mean; ``solved`` says which, ``steps_to_solve`` gives the env steps
    then, or at the last checkpoint), and the mean greedy return of the checkpoints within the
    first `Protocol.early_episodes` episodes."""
    best = best_checkpoint(greedy, protocol.selection_episodes)
    every = greedy.groupby(["seed", "episode"])["return"].mean()
    steps = greedy.groupby(["seed", "episode"])["steps"].first()
    rows = {}
    for seed, curve in every.groupby(level="seed"):
        curve = curve.droplevel("seed")
        solved = curve.index[curve.to_numpy() >= protocol.solved]
        early = curve[curve.index <= protocol.early_episodes]
        at = steps.loc[seed]
        rows[int(seed)] = {"greedy_best": float(best.loc[int(seed)]),
                           "episodes_to_solve": float(solved[0] if len(solved) else episodes),
                           "solved": bool(len(solved)),
                           "steps_to_solve": int(at.loc[solved[0]] if len(solved) else at.iloc[-1]),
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
        reward = last_returns(tables.episodes, protocol.last)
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


def _compares_with_paper(e: Endpoint, pair: tuple[str, str]) -> bool:
    """Whether the row holds a value of the paper's own measure: the paper's claim (coverage vs
    baseline) on an endpoint the protocol marks so, except the balanced maps, whose APC is
    reference-mode APC, not the paper's per-batch measure."""
    return e.paper and pair == ("coverage", "baseline") and e.key != "apc_balanced"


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
            "paper": PAPER[e.claim] if _compares_with_paper(e, pair) else None,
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


NAMES = {"episodes_to_solve": "episodes to the first greedy evaluation at or above 475"}
"""How the table names an endpoint where the protocol's name says less than the number is."""

PAPER_READING = {
    "consistent with the paper's magnitude": "our 95 % CI holds it",
    "smaller than the paper's": "our 95 % CI excludes it (lies below)",
    "larger than the paper's": "our 95 % CI excludes it (lies above)",
    "opposite sign": "our 95 % CI lies on the other side of 0",
}
"""What each `stats.magnitude_verdict` label says of the paper's estimate and our interval."""


def censoring(per_seed: dict[str, pd.DataFrame]) -> dict[str, tuple[int, int]]:
    """method -> (runs whose greedy evaluation reached the solved level, runs)."""
    return {m: (int(f["solved"].sum()), len(f)) for m, f in per_seed.items()}


def _p_cell(p: float) -> str:
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}" if p < 0.01 else f"{p:.3f}"


def _interval(r: dict, low: str, high: str, fmt: str, unit: str = "") -> str:
    if r["interval"] == "degenerate":
        return f"{r[low]:{fmt}}{unit} (no interval: every resample equal)"
    return f"[{r[low]:{fmt}}, {r[high]:{fmt}}]"


def _sentence(r: dict) -> str:
    if not r["paper"]:
        return r["sign"]
    text = f"{r['sign']}; the paper's +{r['paper']:.1f} %: {PAPER_READING[r['magnitude']]}"
    if r["unit"] == "percentage points":  # the same number read as points
        inside = r["difference_low"] <= r["paper"] <= r["difference_high"]
        text += (f"; read as +{r['paper']:.1f} pp, our difference's CI "
                 f"{'holds' if inside else 'excludes'} it")
    return text


def row_cells(r: dict) -> str:
    """A table row's cells from its endpoint on: endpoint, comparison, paper, increase [CI],
    difference [CI], Holm p, verdict (the cells every protocol's table shares)."""
    unit = {"percentage points": "pp"}.get(r["unit"], r["unit"])
    return (f"{NAMES.get(r['endpoint'], r['name'])} | {r['method']} vs {r['control']} | "
            f"{'+%.1f %%' % r['paper'] if r['paper'] else '—'} | "
            f"{r['estimate']:+.1f} % {_interval(r, 'low', 'high', '+.1f')} | "
            f"{r['difference']:+.3g} {unit} "
            f"{_interval(r, 'difference_low', 'difference_high', '+.3g')} | "
            f"{_p_cell(r['p_holm'])} | {_sentence(r)} |")


def verdict_markdown(rows: list[dict[str, Any]], note: str,
                     censored: dict[str, tuple[int, int]] | None = None) -> str:
    """The verdict table (claim, paper, ours [CI], Holm-adjusted p, verdict), then how it was
    computed, how many runs never reached 475 (`censoring`, when given) and `note`. Rows of a
    protocol other than `PROTOCOL` are headed as exploratory."""
    head = ("" if all(r["confirmatory"] for r in rows) else
            "**Not the confirmatory protocol** (another scale or settings): exploratory rows, "
            "not a verdict.\n\n")
    lines = ["| claim | endpoint | comparison | paper | ours: increase [95 % CI] | "
             "difference [95 % CI] | p (Holm) | verdict |", "|" + "---|" * 8]
    for r in rows:
        lines.append(f"| {'+19.5 % APC' if r['claim'] == 'apc' else '+42.3 % reward'} | "
                     + row_cells(r))
    first = rows[0]
    how = (f"Each row: {first['seeds']} seeds per method, paired by seed. Intervals: paired "
           "percentile bootstrap over seeds; the balanced-map rows resample seeds and the "
           f"{max(r['maps'] for r in rows)} map seeds independently (a crossed bootstrap, so "
           "the map-to-map variance is in the interval). p: two-sided sign-flip permutation "
           f"test of the per-seed differences ({first['test']}), Holm-adjusted within each "
           f"claim's family ({sum(r['claim'] == 'apc' for r in rows)} APC rows, "
           f"{sum(r['claim'] == 'reward' for r in rows)} reward rows); a sign is established "
           f"at Holm p < {ALPHA}. The balanced-map rows answer two questions: their interval "
           "also resamples the map seeds (would other maps give this?), their p tests the "
           "per-seed differences averaged over these maps (it holds the maps fixed). The "
           "paper's +19.5 % and +42.3 % are read as relative increases (our 'increase' column); "
           "where a row is in percentage points, the verdict also reads them as points. "
           "Episodes to 475: fewer is better; a run whose greedy evaluations never reach 475 "
           "counts as the budget")
    if censored:
        how += " (" + ", ".join(f"{m}: {runs - reached} of {runs} runs never reached it"
                                for m, (reached, runs) in censored.items()) + ")"
    how += "."
    questions = "\n".join(f"- *{e.name}*: {e.question}" for e in ENDPOINTS)
    return (head + "\n".join(lines) + "\n\n" + how + " " + note
            + "\n\nThe question each endpoint answers:\n\n" + questions + "\n")


def _established(rows: list[dict]) -> str:
    """How many rows establish each direction, naming the ones that establish the other."""
    better = [r for r in rows if r["sign"] == "sign replicates"]
    worse = [r for r in rows if r["sign"] == "opposite sign established"]
    text = f"better on {len(better)} of {len(rows)} endpoints"
    if worse:
        text += (f", worse on {len(worse)} (" + "; ".join(
            f"{NAMES.get(r['endpoint'], r['name'])} {r['estimate']:+.1f} %" for r in worse) + ")")
    return text


def _paper_metric(rows: list[dict]) -> str:
    """The row of the paper's own measure, in words: does it replicate, and where does the
    paper's estimate lie against our interval."""
    r = next(r for r in rows if r["paper"])
    replicates = {"sign replicates": "replicates in sign", "sign not established":
                  "does not replicate (no sign established)", "opposite sign established":
                  "does not replicate (the opposite sign is established)"}[r["sign"]]
    return (f"On the paper's own measure ({r['name'].split(' (')[0]}) the claim {replicates}: "
            f"{r['estimate']:+.1f} % [{r['low']:+.1f}, {r['high']:+.1f}], Holm p "
            f"{_p_cell(r['p_holm'])}; the paper's +{r['paper']:.1f} %: "
            f"{PAPER_READING[r['magnitude']]}")


OTHER_QUESTIONS = {
    "reward": ("The other reward rows ask other questions than the paper's metric (how good the "
               "best network is, how soon a greedy evaluation reaches 475, the greedy return "
               "over the first 400 episodes, a window chosen from the exploratory seeds 0-49), "
               "so they are not counted as support for the paper's +42.3 %."),
}
"""What a claim's other rows do not show, said beside its summary."""


def _claim_summary(rows: list[dict], claim: str) -> str:
    mine = [r for r in rows if r["claim"] == claim]
    per_pair = "; ".join(f"{pair[0]} vs {pair[1]}: "
                         + _established([r for r in mine if (r["method"], r["control"]) == pair])
                         for pair in dict.fromkeys((r["method"], r["control"]) for r in mine))
    text = (f"**{'Claim 1, +19.5 % APC' if claim == 'apc' else 'Claim 2, +42.3 % reward'}**: "
            f"{_paper_metric(mine)}. Across its endpoints (Holm p < {ALPHA}), {per_pair}.")
    return text + (" " + OTHER_QUESTIONS[claim] if claim in OTHER_QUESTIONS else "")


def summary(rows: list[dict[str, Any]]) -> str:
    """What the verdict table says, one sentence per claim, written from its rows."""
    seeds = rows[0]["seeds"]
    kind = ("fresh confirmatory seeds" if all(r["confirmatory"] for r in rows)
            else "seeds of a protocol other than the fixed one (exploratory)")
    return (f"On {seeds} {kind} per method: "
            + " ".join(_claim_summary(rows, claim) for claim in FAMILIES) + "\n")


def _row_of(rows: list[dict], endpoint: str, control: str) -> dict:
    return next(r for r in rows if r["endpoint"] == endpoint and r["control"] == control)


def _apc_plain(rows: list[dict]) -> str:
    paper = _row_of(rows, "apc_per_batch", "baseline")
    against_uniform = [r for r in rows if r["claim"] == "apc" and r["control"] == "uniform"]
    if paper["sign"] != "sign replicates":
        return (f"Coverage maximization does not raise APC on the paper's measure "
                f"({paper['estimate']:+.1f} %, no sign established).")
    text = (f"Coverage maximization raises APC over the env's own starts "
            f"({paper['estimate']:+.1f} % on the paper's measure, where the paper reports "
            f"+{PAPER['apc']:.1f} %)")
    if not any(r["sign"] == "sign replicates" for r in against_uniform):
        text += (", but starting the episodes uniformly over the same box does as well: the RRT "
                 "adds nothing we could show")
        worse = [r for r in against_uniform if r["sign"] == "opposite sign established"]
        if worse:
            text += f" (uniform starts even do better on {len(worse)} of {len(against_uniform)})"
    return text + "."


def _reward_plain(rows: list[dict]) -> str:
    paper = _row_of(rows, "reward", "baseline")
    found = {"sign replicates": "replicates in sign", "sign not established": "does not replicate",
             "opposite sign established": "does not replicate (the opposite is established)"}
    text = (f"The +{PAPER['reward']:.1f} % reward claim {found[paper['sign']]} on the "
            f"paper's metric, the training return of the last 100 episodes "
            f"({paper['estimate']:+.1f} % [{paper['low']:+.1f}, {paper['high']:+.1f}]).")
    sooner = _row_of(rows, "episodes_to_solve", "baseline")
    if sooner["sign"] == "sign replicates":
        text += (" Coverage runs do reach a greedy return of 475 sooner, a question the paper "
                 "did not ask.")
    return text


def plain(rows: list[dict[str, Any]]) -> str:
    """The verdict in two or three plain sentences, written from the table's rows, for the top
    of the README (no term the table has not defined yet)."""
    kind = "" if all(r["confirmatory"] for r in rows) else "(Exploratory rows.) "
    return kind + _apc_plain(rows) + " " + _reward_plain(rows) + "\n"
