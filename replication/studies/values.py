"""Per-seed values and measures that several studies read the same way: a run's training
return, its best greedy checkpoint, the agent's APC, APC under balanced maps. Each takes the
study's `Measured` and a method and returns one value per seed (`Endpoint.value`'s shape), or,
for the measures, what `Measure.run` returns."""

from __future__ import annotations

from typing import Any

import pandas as pd

from replication.analysis.endpoints import best_checkpoint
from replication.analysis.report import last_returns
from replication.experiment.measure import final_apc
from replication.studies.measures import final_apc_under, final_reference_apc

__all__ = ["training_return", "best_greedy", "agent_apc", "balanced_apc", "measure_balanced",
           "measure_all_states", "balanced_frame"]


def training_return(measured: Any, method: str) -> pd.Series:
    """The mean training return of the last `settings.last` episodes (the paper's metric)."""
    return last_returns(measured.runs[method].episodes, measured.settings.last)


def best_greedy(measured: Any, method: str) -> pd.Series:
    """The best greedy checkpoint, chosen on its first `settings.selection_episodes` episodes and
    scored on the rest."""
    return best_checkpoint(measured.runs[method].greedy, measured.settings.selection_episodes)


def agent_apc(measured: Any, method: str) -> pd.Series:
    """Per-batch APC (%) of the states from step T, from the run's own APC pass."""
    # a run none of whose stored states reached step T has no agent APC: it covered nothing
    apc = 100 * final_apc(measured.runs[method].coverage, "per-batch")
    return apc.reindex(measured.seeds).fillna(0.0)


def balanced_apc(measured: Any, method: str) -> pd.Series:
    """APC (%) under the balanced maps, the mean over map seeds (`measure_balanced`)."""
    return 100 * measured.extra["balanced"][method].mean(axis=0).reindex(measured.seeds)


def measure_balanced(measured: Any, root: Any, workers: Any, progress: bool) -> dict:
    """APC under maps pooling the methods' states in equal shares, one per map seed."""
    s = measured.settings
    return final_reference_apc(measured.configs, measured.seeds, s.balanced_maps(), s.map_seeds,
                               root, workers, progress)


def measure_all_states(measured: Any, root: Any, workers: Any, progress: bool) -> dict:
    """Per-batch APC of every stored state (the paper's measure), `settings.all_states()`."""
    return final_apc_under(measured.configs, measured.seeds, measured.settings.all_states(),
                           "per-batch", root, workers, progress)


def balanced_frame(measured: Any, per_seed: dict) -> pd.DataFrame:
    """The balanced maps' APC per method, map and seed, as evidence."""
    return pd.concat({m: f.stack().rename("apc") for m, f in measured.extra["balanced"].items()},
                     names=["method", "map", "seed"]).reset_index()
