"""Held-out evaluation of trained CartPole agents: greedy episodes from chosen start states.

What does coverage buy? Each final network is run greedily (no exploration, no learning) from
(a) CartPole's own start distribution and (b) a grid of (position, angle) starts over the whole
box, in gymnasium's `CartPoleVectorEnv` (one sub-env per start). Start states come from
`replication.envs.adapters.CartPoleAdapter`, the one owner of CartPole's start rules.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from replication.envs.adapters import CartPoleAdapter
from replication.dqn import Params
from replication.seeding import rng

if TYPE_CHECKING:
    from replication.experiment.config import TrainConfig

__all__ = ["greedy_returns", "start_grid", "evaluate_run", "grid_means"]


def start_grid(low: np.ndarray, high: np.ndarray, n: int) -> np.ndarray:
    """An n x n grid of (x, theta) starts (n*n, 2), cell centres of the box [low, high], x
    varying slowest (row ``i * n + j`` is x cell i, theta cell j)."""
    if n < 1:
        raise ValueError(f"grid size must be positive, got {n}")
    axes = [lo + (np.arange(n) + 0.5) * (hi - lo) / n for lo, hi in zip(low, high)]
    xx, tt = np.meshgrid(*axes, indexing="ij")
    return np.c_[xx.ravel(), tt.ravel()]


def greedy_returns(params: Params, states: np.ndarray, max_steps: int = 500) -> np.ndarray:
    """Returns (n,) of greedy episodes of one network (leading axis 1) from full start `states`
    (n, 4); an episode ends when CartPole terminates or after `max_steps` steps."""
    from replication.envs.greedy import cartpole_play

    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 2 or states.shape[1] != 4:
        raise ValueError(f"states must have shape (n, 4), got {states.shape}")
    return cartpole_play(params, states, len(states), max_steps)


def _evaluate_seed(params: Params, seed: int, adapter: CartPoleAdapter, cells: np.ndarray,
                   episodes: int) -> pd.DataFrame:
    default = adapter.full_states(None, rng(seed, "evaluation/default"), n=episodes)
    on_grid = adapter.full_states(cells, rng(seed, "evaluation/grid"))
    both = np.r_[default, on_grid]
    return pd.DataFrame({
        "seed": np.int64(seed), "kind": ["default"] * episodes + ["grid"] * len(cells),
        "x": both[:, 0], "theta": both[:, 2], "return": greedy_returns(params, both),
    })


def evaluate_run(root: str | Path, config: TrainConfig, seeds: list[int], *,
                 episodes: int = 100, grid: int = 10) -> pd.DataFrame:
    """Greedy held-out returns of every stored final network of a CartPole run: `episodes`
    episodes from CartPole's own starts and one from each cell centre of a `grid` x `grid`
    (x, theta) grid over the box. Cached beside the run (``evaluation-<hash>.parquet``, keyed by
    the protocol and the evaluation code).

    Columns: seed, kind (``default`` or ``grid``), x, theta, return.
    """
    from replication.experiment.provenance import code_fingerprint, config_hash
    from replication.experiment.store import RunStore, read_parquet, write_parquet

    if config.env != "cartpole":
        raise ValueError(f"held-out evaluation is implemented for cartpole, got {config.env!r}")
    store = RunStore.of(root, config)
    key = {"episodes": episodes, "grid": grid, "code": code_fingerprint("evaluation")}
    path = store.dir / f"evaluation-{config_hash(key)}.parquet"
    if path.exists():
        cached = read_parquet(path)
        if set(seeds) <= set(cached["seed"]):
            return cached[cached["seed"].isin(seeds)].reset_index(drop=True)
    networks = store.networks()
    missing = sorted(set(seeds) - set(networks))
    if missing:
        raise ValueError(f"no stored network for seeds {missing} of {store.dir}")
    adapter = CartPoleAdapter()
    cells = start_grid(adapter.low, adapter.high, grid)
    frames = [_evaluate_seed([networks[s][f"p{j}"] for j in range(len(networks[s]))], s, adapter,
                             cells, episodes) for s in sorted(seeds)]
    out = pd.concat(frames, ignore_index=True)
    write_parquet(path, out)
    return out


def grid_means(evaluation: pd.DataFrame, grid: int) -> np.ndarray:
    """Mean greedy return over seeds per grid start, as an image (grid, grid): [i, j] is x cell i,
    theta cell j (the order of `start_grid`, kept by row position, never by sorting floats)."""
    cells = evaluation[evaluation["kind"] == "grid"]
    per_seed = [g["return"].to_numpy() for _, g in cells.groupby("seed", sort=True)]
    if any(len(r) != grid * grid for r in per_seed):
        raise ValueError(f"every seed needs {grid * grid} grid returns")
    return np.mean(per_seed, axis=0).reshape(grid, grid)
