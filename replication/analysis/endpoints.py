"""Per-seed endpoints from a run's greedy evaluations, as the studies define them: pure functions
over the stored greedy table (columns seed, episode, eval, return, steps), each returning one
value per seed.

A greedy evaluation's first `selection` episodes choose a checkpoint; the others (its "fresh"
episodes, from their own start streams) score it, so that the maximum over noisy snapshots is
never its own score.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

__all__ = ["best_checkpoint", "greedy_endpoints", "final_greedy", "greedy_halves",
           "greedy_curves", "greedy_auc_steps", "greedy_auc_budget", "censoring"]


def _fresh(greedy: pd.DataFrame, selection: int) -> pd.DataFrame:
    fresh = greedy[greedy["eval"] >= selection]
    if fresh.empty:
        raise ValueError("the greedy table has no fresh episodes (eval >= selection_episodes)")
    return fresh


def best_checkpoint(greedy: pd.DataFrame, selection_episodes: int) -> pd.Series:
    """Per seed, the fresh greedy return of its best checkpoint: chosen on the first
    `selection_episodes` greedy episodes of each evaluation (the first checkpoint of the highest
    score), scored on the others."""
    chosen = greedy["eval"] < selection_episodes
    select = greedy[chosen].groupby(["seed", "episode"])["return"].mean()
    fresh = _fresh(greedy, selection_episodes).groupby(["seed", "episode"])["return"].mean()
    return pd.Series({int(seed): float(fresh.loc[(seed, select.loc[seed].idxmax())])
                      for seed in select.index.get_level_values("seed").unique()},
                     name="greedy_best").rename_axis("seed")


def greedy_endpoints(greedy: pd.DataFrame, selection_episodes: int, solved: float,
                     early_episodes: int, episodes: int) -> pd.DataFrame:
    """Per seed: ``greedy_best`` (`best_checkpoint`); ``episodes_to_solve``, the training episode
    of the first checkpoint whose mean greedy return (all its episodes) reaches `solved`, or the
    budget `episodes` when none does (a restricted mean; ``solved`` says which, and
    ``steps_to_solve`` gives the env steps then, or at the last checkpoint); ``greedy_auc``, the
    mean greedy return of the checkpoints within the first `early_episodes` episodes."""
    best = best_checkpoint(greedy, selection_episodes)
    every = greedy.groupby(["seed", "episode"])["return"].mean()
    steps = greedy.groupby(["seed", "episode"])["steps"].first()
    rows = {}
    for seed, curve in every.groupby(level="seed"):
        curve = curve.droplevel("seed")
        reached = curve.index[curve.to_numpy() >= solved]
        early = curve[curve.index <= early_episodes]
        at = steps.loc[seed]
        rows[int(seed)] = {"greedy_best": float(best.loc[int(seed)]),
                           "episodes_to_solve": float(reached[0] if len(reached) else episodes),
                           "solved": bool(len(reached)),
                           "steps_to_solve": int(at.loc[reached[0]] if len(reached)
                                                 else at.iloc[-1]),
                           "greedy_auc": float(early.mean()) if len(early) else np.nan}
    return pd.DataFrame.from_dict(rows, orient="index").rename_axis("seed")


def final_greedy(greedy: pd.DataFrame, selection_episodes: int) -> pd.Series:
    """Per seed, the fresh greedy return of the last checkpoint (the final network)."""
    fresh = _fresh(greedy, selection_episodes)
    last = fresh[fresh["episode"] == fresh.groupby("seed")["episode"].transform("max")]
    return last.groupby("seed")["return"].mean()


def greedy_halves(greedy: pd.DataFrame, selection_episodes: int, early: int) -> pd.DataFrame:
    """Per seed, the mean fresh greedy return of the checkpoints at training episode `early` or
    before (``greedy_early``) and after it (``greedy_late``)."""
    fresh = _fresh(greedy, selection_episodes)
    late = fresh["episode"] > early
    return pd.DataFrame({"greedy_early": fresh[~late].groupby("seed")["return"].mean(),
                         "greedy_late": fresh[late].groupby("seed")["return"].mean()})


def greedy_auc_steps(greedy: pd.DataFrame, selection_episodes: int) -> pd.Series:
    """Per seed, the area under its fresh greedy return over env steps (trapezoids between its
    checkpoints, by the ``steps`` column) divided by the steps it spans: the mean greedy return
    over the step budget, which weighs checkpoints by the steps between them, not by count."""
    fresh = _fresh(greedy, selection_episodes)
    out = {}
    for seed, run in fresh.groupby("seed"):
        curve = run.groupby("steps")["return"].mean()
        x, y = curve.index.to_numpy(np.float64), curve.to_numpy(np.float64)
        out[int(seed)] = float(y[0] if len(y) == 1 else np.trapezoid(y, x) / (x[-1] - x[0]))
    return pd.Series(out, name="greedy_auc").rename_axis("seed")


def greedy_auc_budget(greedy: pd.DataFrame, selection_episodes: int, budget: int) -> pd.Series:
    """Per seed, the mean fresh greedy return over the first `budget` env steps: the area under
    the curve of its checkpoints (trapezoids, by ``steps``) from the first checkpoint to
    `budget`, divided by that span. A run that stopped before `budget` (its episodes all done)
    keeps its last checkpoint's return to the end, so every run is judged over the same steps."""
    if budget < 1:
        raise ValueError(f"budget must be a positive number of env steps, got {budget}")
    fresh, out = _fresh(greedy, selection_episodes), {}
    for seed, run in fresh.groupby("seed"):
        curve = run.groupby("steps")["return"].mean()
        x, y = curve.index.to_numpy(np.float64), curve.to_numpy(np.float64)
        if x[0] >= budget:
            raise ValueError(f"seed {seed}: its first checkpoint ({x[0]:.0f} steps) is not "
                             f"before the budget of {budget} steps")
        inside = x <= budget
        x, y = np.r_[x[inside], budget], np.r_[y[inside], np.interp(budget, x, y)]
        out[int(seed)] = float(np.trapezoid(y, x) / (x[-1] - x[0]))
    return pd.Series(out, name="greedy_auc").rename_axis("seed")


def greedy_curves(runs: dict[str, Any], selection_episodes: int,
                  axis: str = "episode") -> dict[str, tuple]:
    """method -> (checkpoints (T,): training episodes, or env steps with ``axis="steps"``;
    fresh greedy return per seed and checkpoint (runs, T)), for
    `replication.analysis.plots.figure_greedy_curves`."""
    if axis not in ("episode", "steps"):
        raise ValueError(f"axis must be 'episode' or 'steps', got {axis!r}")
    out = {}
    for method, tables in runs.items():
        fresh = _fresh(tables.greedy, selection_episodes)
        table = fresh.groupby(["seed", axis])["return"].mean().unstack(axis)
        out[method] = (table.columns.to_numpy(), table.to_numpy())
    return out


def censoring(per_seed: dict[str, pd.DataFrame]) -> dict[str, tuple[int, int]]:
    """method -> (runs whose greedy evaluation reached the solved level, runs)."""
    return {m: (int(f["solved"].sum()), len(f)) for m, f in per_seed.items()}
