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
from replication.analysis.effects import Equivalence, NumberedEffect, adjust, measure
from replication.analysis.verdict import best_checkpoint
from replication.experiment.measure import final_apc
from replication.protocol2 import (ALPHA, COMPARISONS, ENDPOINTS, EQUIVALENCE, EQUIVALENCE_MARGIN,
                                   FAMILIES, PAPER, SENSITIVITY, Protocol2)

__all__ = ["seed_endpoints", "rows", "equivalence_rows", "sensitivity_rows", "lattice_rows",
           "field_rows", "REWARD_ENDPOINTS", "PANELS", "PROFILES"]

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


def rows(per_seed: dict[str, pd.DataFrame], protocol: Any, endpoints: tuple = ENDPOINTS,
         comparisons: tuple = COMPARISONS, families: tuple = FAMILIES,
         number: int = 2) -> list[NumberedEffect]:
    """Every primary endpoint for every comparison (`effects.measure`: a paired bootstrap over
    seeds), Holm-adjusted within its family, with its sign verdict and, on the paper's own
    metric, where the paper's estimate lies; the second protocol's unless another's
    `endpoints`, `comparisons`, `families` and `number` are given."""
    seeds = list(protocol.seeds)
    measured = []
    for e in endpoints:
        for pair in comparisons:
            t, c = (per_seed[m].loc[seeds, e.key].to_numpy(np.float64) for m in pair)
            paper = PAPER[e.claim] if e.paper and pair == ("coverage", "baseline") else None
            measured.append(measure(e, pair, t, c, protocol, stats.paired_bootstrap, paper))
    return adjust(measured, families, protocol.confirmatory, NumberedEffect, protocol=number,
                  min_step=protocol.min_step)


def equivalence_rows(per_seed: dict[str, pd.DataFrame],
                     protocol: Protocol2) -> list[Equivalence]:
    """The equivalence test of `EQUIVALENCE` on every endpoint of `EQUIVALENCE_MARGIN`."""
    seeds, (t, c) = list(protocol.seeds), EQUIVALENCE
    out = []
    for key, margin in EQUIVALENCE_MARGIN.items():
        r = stats.equivalence(per_seed[t].loc[seeds, key], per_seed[c].loc[seeds, key], margin,
                              ALPHA, tests=len(EQUIVALENCE_MARGIN),
                              resamples=protocol.resamples, seed=protocol.stat_seed)
        out.append(Equivalence(endpoint=key, comparison=f"{t} vs {c}", **r,
                               confirmatory=protocol.confirmatory))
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


PANELS = (("coverage", "Coverage by the agent (states from step 20)"),
          ("reward", "Claim 2 under Double DQN: +42.3 % reward"))
"""The second protocol's panels of `replication.analysis.plots.figure_verdict`."""


PROFILES = {"reward": "training return, last 100 episodes",
            "greedy_best": "best checkpoint, fresh greedy return",
            "greedy_final": "final network, fresh greedy return"}
"""The reward endpoints whose performance profiles the notebook draws, with their axis labels."""
