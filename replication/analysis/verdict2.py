"""The second protocol's rows (`replication.protocol2`), from a measured `Study2`.

Primary rows: every endpoint for every comparison, paired by seed, percent of the control and
absolute difference, each with a 95 % paired percentile bootstrap interval, a two-sided sign-flip
p, Holm-adjusted within its family. Then the equivalence test of coverage vs uniform, and the
exploratory rows: the sensitivity grid of the paper's per-batch APC, the agent lattice at other
cell sides, and the field's descriptive statistics of the reward endpoints (IQM with bootstrap
intervals, probability of improvement, performance profiles).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from replication.analysis import stats
from replication.analysis.report import last_returns
from replication.analysis.verdict import best_checkpoint, sign_verdict
from replication.experiment.measure import final_apc
from replication.protocol2 import (ALPHA, COMPARISONS, ENDPOINTS, EQUIVALENCE, EQUIVALENCE_MARGIN,
                                   FAMILIES, PAPER, SENSITIVITY, Protocol2)

__all__ = ["seed_endpoints", "rows", "equivalence_rows", "sensitivity_rows", "lattice_rows",
           "field_rows", "REWARD_ENDPOINTS", "CLAIMS", "PANELS", "markdown", "plain",
           "sensitivity_markdown", "PROFILES", "row_of", "said", "protocol_table"]

REWARD_ENDPOINTS = tuple(e.key for e in ENDPOINTS if e.claim == "reward")


def _final_greedy(greedy: pd.DataFrame, selection: int) -> pd.Series:
    """Per seed, the fresh greedy return of the last checkpoint (the final network)."""
    fresh = greedy[greedy["eval"] >= selection]
    last = fresh[fresh["episode"] == fresh.groupby("seed")["episode"].transform("max")]
    return last.groupby("seed")["return"].mean()


def seed_endpoints(study: Any) -> dict[str, pd.DataFrame]:
    """method -> one row per seed, a column per endpoint of `ENDPOINTS` (agent APC in percent)."""
    protocol: Protocol2 = study.protocol
    out = {}
    for method, tables in study.runs.items():
        reward = last_returns(tables.episodes, protocol.last)
        frame = pd.DataFrame({
            "agent_lattice": study.lattice[method][1.0],
            "agent_apc": 100 * final_apc(tables.coverage, "per-batch").reindex(reward.index),
            "reward": reward,
            "greedy_best": best_checkpoint(tables.greedy, protocol.selection_episodes),
            "greedy_final": _final_greedy(tables.greedy, protocol.selection_episodes)})
        # a run none of whose stored states reached step T has no agent APC: it covered nothing
        out[method] = frame.fillna({"agent_apc": 0.0}).rename_axis("seed")
    return out


def _row(e: Any, pair: tuple[str, str], t: np.ndarray, c: np.ndarray, protocol: Any,
         number: int = 2) -> dict:
    kw = dict(confidence=0.95, resamples=protocol.resamples, seed=protocol.stat_seed)
    percent = stats.paired_bootstrap(t, c, "percent", **kw)
    difference = stats.paired_bootstrap(t, c, "difference", **kw)
    test = stats.sign_flip_test(t - c, protocol.permutations, protocol.stat_seed)
    paper = PAPER[e.claim] if e.paper and pair == ("coverage", "baseline") else None
    return {"protocol": number, "claim": e.claim, "endpoint": e.key, "name": e.name,
            "question": e.question, "method": pair[0], "control": pair[1], "unit": e.difference,
            "higher_is_better": e.higher_is_better, "paper": paper,
            "estimate": percent["estimate"], "low": percent["low"], "high": percent["high"],
            "interval": percent["interval"], "difference": difference["estimate"],
            "difference_low": difference["low"], "difference_high": difference["high"],
            "treatment_mean": percent["treatment_mean"], "control_mean": percent["control_mean"],
            "seeds": int(len(t)), "maps": 1, "p": test["p"], "test": test["method"],
            "min_step": protocol.min_step}


def rows(per_seed: dict[str, pd.DataFrame], protocol: Any, endpoints: tuple = ENDPOINTS,
         comparisons: tuple = COMPARISONS, families: tuple = FAMILIES,
         number: int = 2) -> list[dict[str, Any]]:
    """Every primary endpoint for every comparison, Holm-adjusted within its family, with its
    sign verdict and, on the paper's own metric, where the paper's estimate lies; the second
    protocol's unless another's `endpoints`, `comparisons`, `families` and `number` are given."""
    seeds = list(protocol.seeds)
    out = [_row(e, pair, *(per_seed[m].loc[seeds, e.key].to_numpy(np.float64) for m in pair),
                protocol, number) for e in endpoints for pair in comparisons]
    for family in families:
        members = [r for r in out if r["claim"] == family]
        for r, p in zip(members, stats.holm([r["p"] for r in members])):
            r["p_holm"] = float(p)
    for r in out:
        r["sign"] = sign_verdict(r["estimate"], r["p_holm"], r["higher_is_better"])
        r["magnitude"] = (stats.magnitude_verdict(r["low"], r["high"], r["paper"])
                          if r["paper"] is not None else None)
        r["confirmatory"] = protocol.confirmatory
    return out


def equivalence_rows(per_seed: dict[str, pd.DataFrame], protocol: Protocol2) -> list[dict]:
    """The equivalence test of `EQUIVALENCE` on every endpoint of `EQUIVALENCE_MARGIN`."""
    seeds, (t, c) = list(protocol.seeds), EQUIVALENCE
    out = []
    for key, margin in EQUIVALENCE_MARGIN.items():
        r = stats.equivalence(per_seed[t].loc[seeds, key], per_seed[c].loc[seeds, key], margin,
                              ALPHA, tests=len(EQUIVALENCE_MARGIN),
                              resamples=protocol.resamples, seed=protocol.stat_seed)
        out.append({"endpoint": key, "comparison": f"{t} vs {c}", **r,
                    "confirmatory": protocol.confirmatory})
    return out


def sensitivity_rows(sensitivity: pd.DataFrame, protocol: Protocol2) -> list[dict]:
    """Exploratory: coverage vs baseline, per-batch APC of every stored state at episode 1000,
    under each setting and cell side; with the sign and where the paper's +19.5 % lies."""
    out = []
    for (label, cell), g in sensitivity.groupby(["setting", "cell_size"], sort=False):
        t, c = (g[g["method"] == m].set_index("seed")["apc"].sort_index().to_numpy() * 100
                for m in ("coverage", "baseline"))
        r = stats.paired_bootstrap(t, c, "percent", resamples=protocol.resamples,
                                   seed=protocol.stat_seed)
        p = stats.sign_flip_test(t - c, protocol.permutations, protocol.stat_seed)["p"]
        out.append({"setting": label, "cell_size": float(cell), "seeds": len(t),
                    "coverage APC %": r["treatment_mean"], "baseline APC %": r["control_mean"],
                    "estimate": r["estimate"], "low": r["low"], "high": r["high"], "p": p,
                    "paper": stats.magnitude_verdict(r["low"], r["high"], PAPER["apc"])})
    order = {s.label: i for i, s in enumerate(SENSITIVITY)}
    return sorted(out, key=lambda r: (order[r["setting"]], r["cell_size"]))


def lattice_rows(lattice: dict[str, pd.DataFrame], protocol: Protocol2) -> list[dict]:
    """Exploratory: the agent lattice at every cell factor, for every comparison."""
    out = []
    for factor in lattice["baseline"].columns:
        for pair in COMPARISONS:
            t, c = (lattice[m].loc[list(protocol.seeds), factor].to_numpy(np.float64)
                    for m in pair)
            r = stats.paired_bootstrap(t, c, "percent", resamples=protocol.resamples,
                                       seed=protocol.stat_seed)
            out.append({"cell factor": float(factor), "comparison": f"{pair[0]} vs {pair[1]}",
                        "treatment cells": r["treatment_mean"], "control cells": r["control_mean"],
                        "estimate": r["estimate"], "low": r["low"], "high": r["high"]})
    return out


def field_rows(per_seed: dict[str, pd.DataFrame], protocol: Protocol2) -> list[dict]:
    """Exploratory, as RL papers report (rliable's definitions): per reward endpoint and method,
    the IQM with a 95 % bootstrap interval over runs; per comparison, the probability of
    improvement (a run of the treatment beats a run of the control, unpaired)."""
    seeds, out = list(protocol.seeds), []
    for key in REWARD_ENDPOINTS:
        scores = {m: per_seed[m].loc[seeds, key].to_numpy(np.float64) for m in per_seed}
        for method, values in scores.items():
            r = stats.iqm_interval(values, resamples=protocol.resamples, seed=protocol.stat_seed)
            out.append({"endpoint": key, "what": f"IQM, {method}", **r})
        for t, c in COMPARISONS:
            out.append({"endpoint": key, "what": f"P(improvement), {t} over {c}",
                        "estimate": stats.probability_of_improvement(scores[t], scores[c]),
                        "low": None, "high": None})
    return out


CLAIMS = {"coverage": "agent coverage", "reward": "+42.3 % reward"}
"""How the table names each family."""

PANELS = (("coverage", "Coverage by the agent (states from step 20)"),
          ("reward", "Claim 2 under Double DQN: +42.3 % reward"))
"""The second protocol's panels of `replication.analysis.plots.figure_verdict`."""


def protocol_table(rows: list[dict], claims: dict[str, str], which: str) -> str:
    """A numbered protocol's rows as a table (its number, the question of each row's family by
    `claims`, then the cells every protocol's table shares), headed as exploratory unless every
    row is `which` protocol as fixed."""
    from replication.analysis.verdict import row_cells

    head = ("" if all(r["confirmatory"] for r in rows) else
            f"**Not {which} as fixed** (another scale or settings): exploratory rows, not a "
            "verdict.\n\n")
    lines = ["| protocol | question | endpoint | comparison | paper | ours: increase [95 % CI] | "
             "difference [95 % CI] | p (Holm) | verdict |", "|" + "---|" * 9]
    lines += [f"| {r['protocol']} | {claims[r['claim']]} | " + row_cells(r) for r in rows]
    return head + "\n".join(lines)


def markdown(rows: list[dict], equivalence: list[dict], note: str) -> str:
    """The second protocol's table (every row marked ``protocol 2``), the equivalence test, how
    both were computed, and `note`."""
    table = protocol_table(rows, CLAIMS, "the second protocol")
    eq = ["| endpoint | comparison | increase | interval | margin | equivalent? |",
          "|" + "---|" * 6]
    for r in equivalence:
        eq.append(f"| {r['endpoint']} | {r['comparison']} | {r['estimate']:+.1f} % | "
                  f"{100 * r['confidence']:.2f} %: [{r['low']:+.1f}, {r['high']:+.1f}] | "
                  f"±{r['margin']:g} % | {'yes' if r['equivalent'] else 'not shown'} |")
    first = rows[0]
    how = (f"Each row: {first['seeds']} seeds per method (200-249, never used before), paired "
           "by seed, Double DQN. Intervals: paired percentile bootstrap over seeds. p: two-sided "
           f"sign-flip permutation test ({first['test']}), Holm-adjusted within each family "
           f"({sum(r['claim'] == 'coverage' for r in rows)} agent-coverage rows, "
           f"{sum(r['claim'] == 'reward' for r in rows)} reward rows). Agent coverage counts only "
           f"the stored states at step {first['min_step']} of their episode or later.")
    eq_how = ("Equivalence (two one-sided tests by interval inclusion, Bonferroni over the "
              f"{len(equivalence)} endpoints): coverage and uniform starts are called equivalent "
              "on an endpoint when the interval lies inside the margin, half the paper's "
              "claimed effect; 'not shown' is not evidence of a difference.")
    questions = "\n".join(f"- *{e.name}*: {e.question}" for e in ENDPOINTS)
    return (table + "\n\n" + how + " " + note + "\n\n"
            + "\n".join(eq) + "\n\n" + eq_how
            + "\n\nThe question each endpoint answers:\n\n" + questions + "\n")


def row_of(rows: list[dict], endpoint: str, pair: tuple[str, str]) -> dict:
    """The row of `endpoint` for the comparison `pair` (treatment, control)."""
    return next(r for r in rows if r["endpoint"] == endpoint
                and (r["method"], r["control"]) == pair)


def said(r: dict) -> str:
    """A row's sign, increase, interval and Holm p, as a sentence's words."""
    from replication.analysis.verdict import _p_cell

    word = {"sign replicates": "higher", "opposite sign established": "lower",
            "sign not established": "no difference established"}[r["sign"]]
    return (f"{word} ({r['estimate']:+.1f} % [{r['low']:+.1f}, {r['high']:+.1f}], Holm p "
            f"{_p_cell(r['p_holm'])})")


def plain(rows: list[dict], equivalence: list[dict]) -> str:
    """The second protocol in plain sentences, written from its rows."""
    def row(endpoint: str, pair: tuple[str, str]) -> dict:
        return row_of(rows, endpoint, pair)

    kind = "" if all(r["confirmatory"] for r in rows) else "(Exploratory rows.) "
    late = rows[0]["min_step"]
    lattice, apc = (row(k, ("coverage", "baseline")) for k in ("agent_lattice", "agent_apc"))
    beats = all(r["sign"] == "sign replicates" for r in (lattice, apc))
    text = (f"Counting only the states the agent reached from step {late} of its episodes on, "
            f"coverage maximization {'beats' if beats else 'against'} the env's own starts: "
            f"lattice cells {said(lattice)}, per-batch APC {said(apc)}.")
    over_uniform = [row(k, ("coverage", "uniform")) for k in ("agent_lattice", "agent_apc")]
    if not any(r["sign"] == "sign replicates" for r in over_uniform):
        text += " Uniform starts over the same box do as well: the RRT adds nothing we could show."
    reward = row("reward", ("coverage", "baseline"))
    text += (f" Under Double DQN the +{PAPER['reward']:.1f} % reward claim does not replicate "
             f"on the paper's metric: {said(reward)}." if reward["sign"] != "sign replicates"
             else f" Under Double DQN the paper's reward metric is {said(reward)}.")
    names = {e.key: e.name.split(": ", 1)[-1] for e in ENDPOINTS}
    shown = [names[r["endpoint"]] for r in equivalence if r["equivalent"]]
    text += (f" Coverage and uniform starts are shown equivalent, within half the paper's "
             f"effect, on {len(shown)} of {len(equivalence)} endpoints"
             + (f" ({'; '.join(shown)})." if shown else "."))
    return kind + text + "\n"


def sensitivity_markdown(rows: list[dict]) -> str:
    """The sensitivity grid as a table (exploratory)."""
    lines = ["| setting | cell side | seeds | coverage APC % | baseline APC % | increase [95 % CI] "
             "| p (unadjusted) | the paper's +19.5 % |", "|" + "---|" * 8]
    from replication.analysis.verdict import PAPER_READING

    for r in rows:
        lines.append(f"| {r['setting']} | {r['cell_size']:g} | {r['seeds']} | "
                     f"{r['coverage APC %']:.1f} | {r['baseline APC %']:.1f} | "
                     f"{r['estimate']:+.1f} % [{r['low']:+.1f}, {r['high']:+.1f}] | "
                     f"{r['p']:.3g} | {PAPER_READING[r['paper']]} |")
    return "\n".join(lines) + "\n"


PROFILES = {"reward": "training return, last 100 episodes",
            "greedy_best": "best checkpoint, fresh greedy return",
            "greedy_final": "final network, fresh greedy return"}
"""The reward endpoints whose performance profiles the notebook draws, with their axis labels."""
