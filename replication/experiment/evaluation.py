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
import torch

from replication.envs.adapters import CartPoleAdapter
from replication.dqn import Params
from replication.seeding import rng

if TYPE_CHECKING:
    from replication.experiment.config import TrainConfig

__all__ = ["greedy_returns", "start_grid", "evaluate_run", "held_out", "grid_means"]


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


def _held_out_starts(seed: int, adapter: CartPoleAdapter, cells: np.ndarray,
                     episodes: int) -> np.ndarray:
    """`evaluate_run`'s starts of `seed`: `episodes` default starts, then one per grid cell."""
    default = adapter.full_states(None, rng(seed, "evaluation/default"), n=episodes)
    return np.r_[default, adapter.full_states(cells, rng(seed, "evaluation/grid"))]


def _held_out_seeds(networks: dict, seeds: list[int], episodes: int, grid: int,
                    unit: np.ndarray, factors: tuple[float, ...]) -> tuple[pd.DataFrame, ...]:
    from replication.coverage import lattice_cells
    from replication.envs.greedy import cartpole_rollouts

    adapter = CartPoleAdapter()
    cells, n = start_grid(adapter.low, adapter.high, grid), episodes + grid * grid
    starts = np.concatenate([_held_out_starts(s, adapter, cells, episodes) for s in seeds])
    params = [torch.cat([networks[s][f"p{j}"] for s in seeds])
              for j in range(len(networks[seeds[0]]))]
    returns, states, rows = cartpole_rollouts(params, starts, n)
    on_grid = rows % n >= episodes
    counts = [{"seed": s, "factor": f, "states": int(np.sum(mine)),
               "cells": lattice_cells(states[mine], np.zeros(4), unit, f)}
              for i, s in enumerate(seeds) for mine in [on_grid & (rows // n == i)]
              for f in factors]
    kinds = ["default"] * episodes + ["grid"] * len(cells)
    frame = pd.DataFrame({"seed": np.repeat(np.asarray(seeds, dtype=np.int64), n),
                          "kind": kinds * len(seeds), "x": starts[:, 0], "theta": starts[:, 2],
                          "return": returns})
    return frame, pd.DataFrame(counts)


def held_out(root: str | Path, config: TrainConfig, seeds: list[int], unit: np.ndarray, *,
             which: str = "final", episodes: int = 100, grid: int = 10,
             factors: tuple[float, ...] = (1.0,)) -> tuple[pd.DataFrame, pd.DataFrame]:
    """`evaluate_run`'s greedy episodes (the same starts) of each seed's `which` network
    (``final`` or ``best``, `RunStore.networks`), and what its rollouts from the grid starts
    cover: occupied cells of the lattice of side ``unit * factor`` (every state the network
    acted on, start states included: the grid is the same for every method). Cached beside the
    run. Returns (returns: seed, kind, x, theta, return; cells: seed, factor, states, cells)."""
    from replication.experiment.provenance import code_fingerprint, config_hash
    from replication.experiment.store import RunStore, read_parquet, write_parquet

    if config.env != "cartpole":
        raise ValueError(f"held-out evaluation is implemented for cartpole, got {config.env!r}")
    store, unit = RunStore.of(root, config), np.asarray(unit, dtype=np.float64)
    key = {"which": which, "episodes": episodes, "grid": grid, "unit": unit.tolist(),
           "factors": list(factors), "code": code_fingerprint("evaluation"),
           "runs": store.seed_digests()}
    paths = [store.dir / f"held-out-{config_hash(key)}.{part}.parquet"
             for part in ("returns", "cells")]
    if all(p.exists() for p in paths):
        frames = [read_parquet(p) for p in paths]
        if set(seeds) <= set(frames[0]["seed"]):
            return tuple(f[f["seed"].isin(seeds)].reset_index(drop=True) for f in frames)
    networks = store.networks(which)
    missing = sorted(set(seeds) - set(networks))
    if missing:
        raise ValueError(f"no stored {which} network for seeds {missing} of {store.dir}")
    frames = _held_out_seeds(networks, sorted(seeds), episodes, grid, unit, tuple(factors))
    for path, frame in zip(paths, frames):
        write_parquet(path, frame)
    return frames


def grid_means(evaluation: pd.DataFrame, grid: int) -> np.ndarray:
    """Mean greedy return over seeds per grid start, as an image (grid, grid): [i, j] is x cell i,
    theta cell j (the order of `start_grid`, kept by row position, never by sorting floats)."""
    cells = evaluation[evaluation["kind"] == "grid"]
    per_seed = [g["return"].to_numpy() for _, g in cells.groupby("seed", sort=True)]
    if any(len(r) != grid * grid for r in per_seed):
        raise ValueError(f"every seed needs {grid * grid} grid returns")
    return np.mean(per_seed, axis=0).reshape(grid, grid)
