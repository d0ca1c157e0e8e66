"""The highway study (`replication.protocol3`): train its runs, measure its endpoints.

`run_study3` trains the protocol's methods on its seeds (highway's DQN recipe, every stored state
with its episode step, greedy checkpoints), measures the agent's per-batch APC (states from step
T) and reference-mode APC under each balanced map, and returns the per-seed tables that
`replication.analysis.verdict3` turns into rows. Cached in the store like any sweep.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from replication.experiment.confirmatory import final_reference_apc, trained_and_measured
from replication.experiment.results import RunTables
from replication.protocol3 import METHODS, PROTOCOL3, SEEDS, Protocol3

__all__ = ["Study3", "run_study3", "notebook_protocol3"]


@dataclass(frozen=True)
class Study3:
    """The measured runs of the highway protocol."""

    protocol: Protocol3
    runs: dict[str, RunTables]
    """method -> its tables, with the agent's per-batch APC pass as ``coverage``."""
    balanced: dict[str, pd.DataFrame]
    """method -> final reference-mode APC, one row per map seed and one column per seed."""


def notebook_protocol3(parameters: dict) -> Protocol3:
    """`PROTOCOL3` at the scale of ``notebooks/07_highway_verdict.ipynb``'s parameters: the
    first ``runs`` seeds, the first ``map_seeds`` maps, every other protocol field by name
    (other keys are ignored)."""
    fields = {f.name for f in dataclasses.fields(Protocol3)} - {"seeds", "map_seeds"}
    runs = int(parameters.get("runs", len(SEEDS)))
    maps = int(parameters.get("map_seeds", len(PROTOCOL3.map_seeds)))
    return PROTOCOL3.scaled(seeds=SEEDS[:runs],
                            map_seeds=(PROTOCOL3.map_seeds[:maps] if maps <= len(PROTOCOL3.map_seeds)
                                       else tuple(range(maps))),
                            **{k: v for k, v in parameters.items() if k in fields})


def run_study3(protocol: Protocol3, root: str | Path, workers: int | None = None,
               progress: bool = True) -> Study3:
    """Train and measure the highway study of `protocol` (cached in the store at `root`)."""
    seeds = list(protocol.seeds)
    configs = {m: protocol.train_config(m) for m in METHODS}
    runs = trained_and_measured(configs, seeds, protocol.agent_apc(), root, workers, progress)
    balanced = final_reference_apc(configs, seeds, protocol.balanced_maps(), protocol.map_seeds,
                                   root, workers, progress)
    return Study3(protocol, runs, balanced)
