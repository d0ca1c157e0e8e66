"""What studies measure of their runs besides training: the runs with their APC pass, APC under
maps pooled over methods, and lattices in the raw state space. Each is cached in the store like
any sweep, so a rerun trains and measures nothing twice.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from replication.coverage import lattice_cells
from replication.experiment.config import CoverageConfig, TrainConfig
from replication.experiment.engine import run_sweep
from replication.experiment.measure import final_apc
from replication.experiment.results import RunTables, load, load_coverage
from replication.experiment.store import state_columns
from replication.seeding import rng

__all__ = ["trained_and_measured", "final_reference_apc", "final_apc_under", "random_policy_states",
           "lattice_table", "agent_lattice", "LATTICE_FACTORS", "t_curve", "TERMINATION_BOUNDS",
           "cartpole_lattice_unit"]

LATTICE_FACTORS = (0.5, 1.0, 2.0)
"""Agent-lattice cell sides as multiples of the primary one (1.0); the others are sensitivity
rows."""


def trained_and_measured(configs: dict[str, TrainConfig], seeds: list[int],
                         measure: CoverageConfig, root: str | Path, workers: int | None,
                         progress: bool, chunk_size: int | None = None) -> dict[str, RunTables]:
    """Train `configs` (method -> config) on `seeds` and measure them under `measure` (cached
    in the store at `root`; `chunk_size` runs per training chunk, default one chunk per
    worker); method -> its tables, with that pass as ``coverage``."""
    run_sweep(configs.values(), seeds, coverage=measure, root=root, workers=workers,
              chunk_size=chunk_size, progress=progress)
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


def final_apc_under(configs: dict[str, TrainConfig], seeds: list[int], measure: CoverageConfig,
                    mode: str, root: str | Path, workers: int | None,
                    progress: bool) -> dict[str, pd.Series]:
    """A further APC pass `measure` over the trained `configs` (one sweep), then method -> the
    final APC in `mode` per seed."""
    run_sweep(configs.values(), seeds, coverage=measure, root=root, workers=workers,
              progress=progress)
    return {m: final_apc(load_coverage(root, c, measure, seeds), mode) for m, c in configs.items()}


def random_policy_states(env: str, states: int) -> np.ndarray:
    """`states` random-policy states of `env` from its default starts (stream seed 0): the units
    of a lattice, fixed by the env, not by any compared run."""
    from replication.envs.registry import env_spec
    from replication.envs.rollouts import random_rollout_states

    made, _ = env_spec(env).make(None)
    sample = random_rollout_states(made, None, states, 0)
    made.close()
    return sample


TERMINATION_BOUNDS = (2.4, 0.2095)
"""CartPole-v1's termination bounds on the cart position (m) and the pole angle (rad, 12 deg)."""


def cartpole_lattice_unit(cell: float, velocity_sd: float, states: int) -> np.ndarray:
    """The termination-bound lattice's cell per CartPole state component (x, x', theta,
    theta'): `cell` of the termination bound for position and angle, `velocity_sd` standard
    deviations of `states` default-start random-policy states for the velocities (which have no
    bound)."""
    sd = random_policy_states("cartpole", states).std(axis=0)
    x, theta = TERMINATION_BOUNDS
    return np.array([x * cell, sd[1] * velocity_sd, theta * cell, sd[3] * velocity_sd])


def lattice_table(states: pd.DataFrame, center: np.ndarray, scale: np.ndarray,
                  cells: tuple[float, ...]) -> pd.DataFrame:
    """Occupied lattice cells of each seed's stored states (all batches), per cell side."""
    columns = state_columns(states)
    rows = {int(seed): {cell: lattice_cells(run[columns].to_numpy(np.float64), center, scale,
                                            cell) for cell in cells}
            for seed, run in states.groupby("seed", sort=True)}
    return pd.DataFrame.from_dict(rows, orient="index").rename_axis("seed")


def agent_lattice(states: pd.DataFrame, unit: np.ndarray, min_step: int,
                  factors: tuple[float, ...] = LATTICE_FACTORS) -> pd.DataFrame:
    """Occupied lattice cells of each seed's stored states from step `min_step` (all batches),
    per cell factor; a seed with no such state occupies 0 cells."""
    if "step" not in states.columns:
        raise ValueError("the agent lattice needs each state's episode step: train with "
                         "TrainConfig(record_steps=True)")
    columns = state_columns(states)
    late = states[states["step"].to_numpy() >= min_step]
    rows = {}
    for seed in sorted(states["seed"].unique()):
        run = late[late["seed"].to_numpy() == seed][columns].to_numpy(np.float64)
        rows[int(seed)] = {f: (lattice_cells(run, np.zeros(len(unit)), unit, f) if len(run)
                               else 0) for f in factors}
    return pd.DataFrame.from_dict(rows, orient="index").rename_axis("seed")


def _start_correlation(at: pd.DataFrame, starts: pd.DataFrame, column: str, start: str) -> float:
    """Pearson r of `column` of the states `at` with `start` of their own episodes (NaN under 3
    states or without spread)."""
    joined = at.merge(starts, left_on="state_episode", right_on="episode", how="left")
    if len(joined) < 3 or joined[column].std() == 0 or joined[start].std() == 0:
        return float("nan")
    return float(np.corrcoef(joined[column], joined[start])[0, 1])


def t_curve(states: pd.DataFrame, episodes: pd.DataFrame, unit: np.ndarray,
            steps: tuple[int, ...], count: int, pairs: dict[str, tuple[str, str]],
            factor: float = 1.0) -> pd.DataFrame:
    """Per seed and T of `steps`: the occupied lattice cells (side ``unit * factor``) of `count`
    of its stored states at step T or later, drawn without replacement from the stream
    ``(seed, "studies/t-curve", T)`` (all of them where fewer: ``states`` says how many), so that
    every method and run is counted on as many states; and, per name of `pairs` (state column,
    start column of `episodes`), the correlation of the states at step exactly T with their own
    episode's start. Needs ``step`` and ``state_episode`` (`TrainConfig.record_episodes`)."""
    if not {"step", "state_episode"} <= set(states.columns):
        raise ValueError("the T curve needs each state's step and episode: train with "
                         "TrainConfig(record_steps=True, record_episodes=True)")
    columns, rows = state_columns(states), []
    for seed, run in states.groupby("seed", sort=True):
        own = episodes[episodes["seed"] == seed][["episode", *{s for _, s in pairs.values()}]]
        for t in steps:
            late = run[run["step"].to_numpy() >= t]
            if len(late) > count:
                pick = np.sort(rng(int(seed), "studies/t-curve", t).choice(len(late), count,
                                                                           replace=False))
                late = late.iloc[pick]
            cells = (lattice_cells(late[columns].to_numpy(np.float64), np.zeros(len(unit)), unit,
                                   factor) if len(late) else 0)
            at = run[run["step"].to_numpy() == t]
            rows.append({"seed": int(seed), "T": t, "states": len(late), "cells": cells,
                         **{f"r_{name}": _start_correlation(at, own, column, start)
                            for name, (column, start) in pairs.items()}})
    return pd.DataFrame(rows)
