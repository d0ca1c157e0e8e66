"""The confirmatory study of `replication.protocol`: train its runs, measure every endpoint.

`run_study` trains the protocol's methods on its seeds with the per-batch APC pass, measures
reference-mode APC under each comparison's balanced maps, and returns the per-seed tables that
`replication.analysis.verdict` turns into the verdict table. Everything is cached in the store
like any sweep: a rerun trains and measures nothing twice.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from replication.coverage import lattice_cells
from replication.experiment.engine import run_sweep
from replication.experiment.config import CoverageConfig, TrainConfig
from replication.experiment.results import RunTables, load, load_coverage
from replication.experiment.measure import final_apc
from replication.experiment.store import state_columns
from replication.protocol import (COMPARISONS, CONFIRMATORY_SEEDS, METHODS, PROTOCOL, Protocol)

__all__ = ["Study", "run_study", "notebook_protocol", "lattice_standardization", "lattice_table",
           "trained_and_measured", "final_reference_apc"]


@dataclass(frozen=True)
class Study:
    """The measured confirmatory runs."""

    protocol: Protocol
    runs: dict[str, RunTables]
    """method -> its tables, with the per-batch APC pass as ``coverage``."""
    balanced: dict[tuple[str, str], dict[str, pd.DataFrame]]
    """(treatment, control) -> method -> final reference-mode APC, one row per map seed and one
    column per seed."""
    lattice: dict[str, pd.DataFrame]
    """method -> occupied lattice cells, one row per seed and one column per cell side."""


def notebook_protocol(parameters: dict) -> Protocol:
    """`PROTOCOL` at the scale of ``notebooks/05_verdict.ipynb``'s parameters: the first ``runs``
    confirmatory seeds, ``map_seeds`` maps, every other protocol field by name (keys that are no
    field of `Protocol`, such as ``workers``, are ignored)."""
    fields = {f.name for f in dataclasses.fields(Protocol)} - {"seeds", "map_seeds"}
    maps = int(parameters.get("map_seeds", len(PROTOCOL.map_seeds)))
    return PROTOCOL.scaled(
        seeds=CONFIRMATORY_SEEDS[:int(parameters.get("runs", len(CONFIRMATORY_SEEDS)))],
        map_seeds=(PROTOCOL.map_seeds[:maps] if maps <= len(PROTOCOL.map_seeds)
                   else tuple(range(maps))),
        **{k: v for k, v in parameters.items() if k in fields})


def lattice_standardization(protocol: Protocol) -> tuple[np.ndarray, np.ndarray]:
    """Mean and sd of CartPole's default-start random-policy states: the lattice's units (fixed
    by the env, not by any compared run)."""
    from replication.envs.registry import env_spec
    from replication.envs.rollouts import random_rollout_states

    env, _ = env_spec("cartpole").make(None)
    states = random_rollout_states(env, None, protocol.lattice_states, 0)
    env.close()
    return states.mean(axis=0), states.std(axis=0)


def lattice_table(states: pd.DataFrame, center: np.ndarray, scale: np.ndarray,
                  cells: tuple[float, ...]) -> pd.DataFrame:
    """Occupied lattice cells of each seed's stored states (all batches), per cell side."""
    columns = state_columns(states)
    rows = {int(seed): {cell: lattice_cells(run[columns].to_numpy(np.float64), center, scale,
                                            cell) for cell in cells}
            for seed, run in states.groupby("seed", sort=True)}
    return pd.DataFrame.from_dict(rows, orient="index").rename_axis("seed")


def trained_and_measured(configs: dict[str, TrainConfig], seeds: list[int],
                         measure: CoverageConfig, root: str | Path, workers: int | None,
                         progress: bool) -> dict[str, RunTables]:
    """Train `configs` (method -> config) on `seeds` and measure them under `measure` (cached
    in the store at `root`); method -> its tables, with that pass as ``coverage``."""
    run_sweep(configs.values(), seeds, coverage=measure, root=root, workers=workers,
              progress=progress)
    return {m: load(root, c, measure, seeds) for m, c in configs.items()}


def final_reference_apc(configs: dict[str, TrainConfig], seeds: list[int],
                        maps: list[CoverageConfig], map_seeds: tuple[int, ...], root: str | Path,
                        workers: int | None, progress: bool) -> dict[str, pd.DataFrame]:
    """Each map's reference-mode pass over the trained `configs` (one sweep per map), then
    method -> final APC, a row per map of `map_seeds` and a column per seed."""
    for measure in maps:
        run_sweep(configs.values(), seeds, coverage=measure, root=root, workers=workers,
                  progress=progress)
    return {m: pd.DataFrame([final_apc(load_coverage(root, c, measure, seeds), "reference")
                             for measure in maps], index=pd.Index(map_seeds, name="map"))
            for m, c in configs.items()}


def run_study(protocol: Protocol, root: str | Path, workers: int | None = None,
              progress: bool = True) -> Study:
    """Train and measure the confirmatory study of `protocol` (cached in the store at `root`)."""
    seeds = list(protocol.seeds)
    configs = {m: protocol.train_config(m) for m in METHODS}
    runs = trained_and_measured(configs, seeds, protocol.per_batch(), root, workers, progress)
    balanced = {pair: final_reference_apc({m: configs[m] for m in pair}, seeds,
                                          protocol.balanced_maps(*pair), protocol.map_seeds,
                                          root, workers, progress)
                for pair in COMPARISONS}
    center, scale = lattice_standardization(protocol)
    lattice = {m: lattice_table(t.states, center, scale, protocol.lattice_cells)
               for m, t in runs.items()}
    return Study(protocol, runs, balanced, lattice)
