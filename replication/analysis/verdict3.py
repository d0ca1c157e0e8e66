"""The highway protocol's rows (`replication.protocol3`), from a measured `Study3`.

Primary rows: every endpoint for every comparison, paired by seed, percent of the control and
absolute difference, each with a 95 % paired percentile bootstrap interval, a two-sided sign-flip
p, Holm-adjusted within its family (the second protocol's row, `verdict2.rows`). The paper gives
no number for highway-env, so a row's verdict is about the sign only. The table and its
sentences: `replication.analysis.render`.
"""

from __future__ import annotations

from typing import Any

import pandas as pd

from replication.analysis import verdict2
from replication.analysis.effects import NumberedEffect
from replication.analysis.report import last_returns
from replication.analysis.verdict import best_checkpoint
from replication.experiment.measure import final_apc
from replication.protocol3 import COMPARISONS, ENDPOINTS, FAMILIES, Protocol3

__all__ = ["seed_endpoints", "greedy_halves", "greedy_curves", "rows", "PANELS", "PROFILES"]


def greedy_halves(greedy: pd.DataFrame, selection: int, early: int) -> pd.DataFrame:
    """Per seed, the mean fresh greedy return (evaluation episodes from `selection` on) of the
    checkpoints at training episode `early` or before (``greedy_early``) and after it
    (``greedy_late``)."""
    fresh = greedy[greedy["eval"] >= selection]
    if fresh.empty:
        raise ValueError("the greedy table has no fresh episodes (eval >= selection_episodes)")
    late = fresh["episode"] > early
    return pd.DataFrame({"greedy_early": fresh[~late].groupby("seed")["return"].mean(),
                         "greedy_late": fresh[late].groupby("seed")["return"].mean()})


def greedy_curves(runs: dict[str, Any], selection: int) -> dict[str, tuple]:
    """method -> (checkpoint episodes (T,), fresh greedy return per seed and checkpoint
    (runs, T)), for `replication.analysis.plots.figure_greedy_curves`."""
    out = {}
    for method, tables in runs.items():
        fresh = tables.greedy[tables.greedy["eval"] >= selection]
        table = fresh.groupby(["seed", "episode"])["return"].mean().unstack("episode")
        out[method] = (table.columns.to_numpy(), table.to_numpy())
    return out


def seed_endpoints(study: Any) -> dict[str, pd.DataFrame]:
    """method -> one row per seed, a column per endpoint of `ENDPOINTS` (APC in percent)."""
    protocol: Protocol3 = study.protocol
    out = {}
    for method, tables in study.runs.items():
        reward = last_returns(tables.episodes, protocol.last)
        halves = greedy_halves(tables.greedy, protocol.selection_episodes, protocol.early_episodes)
        frame = pd.DataFrame({
            "apc_balanced": 100 * study.balanced[method].mean(axis=0).reindex(reward.index),
            "agent_apc": 100 * final_apc(tables.coverage, "per-batch").reindex(reward.index),
            "reward": reward,
            "greedy_best": best_checkpoint(tables.greedy, protocol.selection_episodes),
            "greedy_early": halves["greedy_early"], "greedy_late": halves["greedy_late"]})
        # a run none of whose stored states reached step T has no agent APC: it covered nothing
        out[method] = frame.fillna({"agent_apc": 0.0}).rename_axis("seed")
    return out


def rows(per_seed: dict[str, pd.DataFrame], protocol: Protocol3) -> list[NumberedEffect]:
    """Every primary endpoint for every comparison, Holm-adjusted within its family."""
    return verdict2.rows(per_seed, protocol, ENDPOINTS, COMPARISONS, FAMILIES, number=3)


PROFILES = {"reward": "training return, last 100 episodes",
            "greedy_best": "best checkpoint, fresh greedy return",
            "greedy_late": "fresh greedy return, second half"}
"""The reward endpoints whose performance profiles the notebook draws, with their axis labels."""


PANELS = (("coverage", "highway-env: does coverage rise?"),
          ("reward", "highway-env: does the reward rise?"))
"""The highway protocol's panels of `replication.analysis.plots.figure_verdict`."""


