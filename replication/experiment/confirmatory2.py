"""The second confirmatory study (`replication.protocol2`): train its runs, measure its endpoints.

`run_study2` trains the protocol's methods on its seeds (Double DQN, every stored state with its
episode step), measures the agent's per-batch APC (states from step T) and the paper's per-batch
APC under each t-SNE setting of the sensitivity grid, and returns the per-seed tables that
`replication.analysis.verdict2` turns into rows. Cached in the store like any sweep.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from replication.coverage import lattice_cells
from replication.experiment.confirmatory import trained_and_measured
from replication.experiment.results import RunTables
from replication.experiment.measure import setting_sensitivity
from replication.experiment.store import state_columns
from replication.protocol2 import METHODS, PROTOCOL2, SENSITIVITY, SEEDS, TERMINATION_BOUNDS, Protocol2

__all__ = ["Study2", "run_study2", "notebook_protocol2", "agent_lattice_unit", "agent_lattice",
           "LATTICE_FACTORS"]

LATTICE_FACTORS = (0.5, 1.0, 2.0)
"""Lattice cell sides as multiples of the primary one (1.0); the others are sensitivity rows."""


@dataclass(frozen=True)
class Study2:
    """The measured runs of the second protocol."""

    protocol: Protocol2
    runs: dict[str, RunTables]
    """method -> its tables, with the agent's per-batch APC pass as ``coverage``."""
    lattice: dict[str, pd.DataFrame]
    """method -> occupied agent-lattice cells, one row per seed, one column per factor."""
    sensitivity: pd.DataFrame
    """Per-batch APC of every stored state under each setting of `SENSITIVITY` (coverage and
    baseline, the first `Protocol2.sensitivity_seeds` seeds)."""


def notebook_protocol2(parameters: dict) -> Protocol2:
    """`PROTOCOL2` at the scale of ``notebooks/06_agent_coverage.ipynb``'s parameters: the first
    ``runs`` seeds, every other protocol field by name (other keys are ignored)."""
    fields = {f.name for f in dataclasses.fields(Protocol2)} - {"seeds"}
    runs = int(parameters.get("runs", len(SEEDS)))
    return PROTOCOL2.scaled(seeds=SEEDS[:runs],
                            **{k: v for k, v in parameters.items() if k in fields})


def agent_lattice_unit(protocol: Protocol2) -> np.ndarray:
    """The primary lattice cell per CartPole state component (x, x', theta, theta'): a fraction
    of the termination bound for position and angle, random-policy sd for the velocities."""
    from replication.envs.registry import env_spec
    from replication.envs.rollouts import random_rollout_states

    env, _ = env_spec("cartpole").make(None)
    sd = random_rollout_states(env, None, protocol.lattice_states, 0).std(axis=0)
    env.close()
    x, theta = TERMINATION_BOUNDS
    return np.array([x * protocol.lattice_cell, sd[1] * protocol.lattice_velocity_sd,
                     theta * protocol.lattice_cell, sd[3] * protocol.lattice_velocity_sd])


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


def run_study2(protocol: Protocol2, root: str | Path, workers: int | None = None,
               progress: bool = True) -> Study2:
    """Train and measure the second study of `protocol` (cached in the store at `root`)."""
    seeds = list(protocol.seeds)
    configs = {m: protocol.train_config(m) for m in METHODS}
    runs = trained_and_measured(configs, seeds, protocol.agent_apc(), root, workers, progress)
    unit = agent_lattice_unit(protocol)
    lattice = {m: agent_lattice(t.states, unit, protocol.min_step) for m, t in runs.items()}
    paired = {m: configs[m] for m in ("coverage", "baseline")}
    sensitivity = setting_sensitivity(root, paired, seeds[:protocol.sensitivity_seeds],
                                      SENSITIVITY, workers=workers, progress=progress)
    return Study2(protocol, runs, lattice, sensitivity)
