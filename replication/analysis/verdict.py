"""The first protocol's rows: one per primary endpoint of `replication.protocol` and comparison.

Per seed, each endpoint is one number (`seed_endpoints`); each row compares two methods paired by
seed, in percent of the control and as an absolute difference, each with a 95 % interval (paired
percentile bootstrap over the 50 seeds; for the balanced maps a crossed bootstrap over seeds and
map seeds), and a p-value from a sign-flip permutation test of the per-seed differences,
Holm-adjusted within the claim's family. The verdict says whether the sign replicates and, where
the paper's number is a value of the measure, whether our interval holds it. The table and its
sentences: `replication.analysis.render`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from replication.analysis import stats
from replication.analysis.effects import Effect, adjust, measure
from replication.analysis.report import last_returns
from replication.experiment.measure import final_apc
from replication.protocol import COMPARISONS, ENDPOINTS, FAMILIES, PAPER, Endpoint, Protocol

__all__ = ["final_apc", "best_checkpoint", "greedy_endpoints", "seed_endpoints", "verdict_rows",
           "lattice_rows", "censoring"]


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


def _compares_with_paper(e: Endpoint, pair: tuple[str, str]) -> bool:
    """Whether the row holds a value of the paper's own measure: the paper's claim (coverage vs
    baseline) on an endpoint the protocol marks so, except the balanced maps, whose APC is
    reference-mode APC, not the paper's per-batch measure."""
    return e.paper and pair == ("coverage", "baseline") and e.key != "apc_balanced"


def verdict_rows(per_seed: dict[str, pd.DataFrame],
                 balanced: dict[tuple[str, str], dict[str, pd.DataFrame]],
                 protocol: Protocol) -> list[Effect]:
    """Every primary endpoint for every comparison of `COMPARISONS` (`effects.measure`: a crossed
    bootstrap over seeds and, for the balanced maps, map seeds), Holm-adjusted within its claim's
    family, with its verdicts (`effects.adjust`)."""
    measured = []
    for e in ENDPOINTS:
        for pair in COMPARISONS:
            if e.key == "apc_balanced":
                maps = balanced[pair]
                t, c = (maps[m].loc[:, list(protocol.seeds)].to_numpy(np.float64) * 100
                        for m in pair)
            else:
                t, c = (per_seed[m].loc[list(protocol.seeds), e.key].to_numpy(np.float64)[None]
                        for m in pair)
            paper = PAPER[e.claim] if _compares_with_paper(e, pair) else None
            measured.append(measure(e, pair, t, c, protocol, stats.crossed_bootstrap, paper))
    return adjust(measured, FAMILIES, protocol.confirmatory)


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


def censoring(per_seed: dict[str, pd.DataFrame]) -> dict[str, tuple[int, int]]:
    """method -> (runs whose greedy evaluation reached the solved level, runs)."""
    return {m: (int(f["solved"].sum()), len(f)) for m, f in per_seed.items()}


