"""Held-out evaluation of trained CartPole agents: greedy episodes from chosen start states.

What does coverage buy? Each final network is run greedily (no exploration, no learning) from
(a) CartPole's own start distribution and (b) a grid of (position, angle) starts over the whole
box, in gymnasium's `CartPoleVectorEnv` (one sub-env per start).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import torch

from replication.dqn import Params, forward
from replication.seeding import rng

if TYPE_CHECKING:
    from replication.config import TrainConfig

__all__ = ["greedy_returns", "start_grid", "default_starts", "evaluate_run"]


def start_grid(low: np.ndarray, high: np.ndarray, n: int) -> np.ndarray:
    """An n x n grid of (x, theta) starts (n*n, 2), cell centres of the box [low, high]."""
    if n < 1:
        raise ValueError(f"grid size must be positive, got {n}")
    axes = [lo + (np.arange(n) + 0.5) * (hi - lo) / n for lo, hi in zip(low, high)]
    xx, tt = np.meshgrid(*axes, indexing="ij")
    return np.c_[xx.ravel(), tt.ravel()]


def default_starts(episodes: int, seed: int) -> np.ndarray:
    """Full CartPole start states (episodes, 4), drawn as CartPole draws them (uniform +-0.05)."""
    return rng(seed, "evaluation/default").uniform(-0.05, 0.05, size=(episodes, 4))


def greedy_returns(params: Params, states: np.ndarray, max_steps: int = 500) -> np.ndarray:
    """Returns (n,) of greedy episodes of one network (leading axis 1) from full start `states`
    (n, 4); an episode ends when CartPole terminates or after `max_steps` steps."""
    from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 2 or states.shape[1] != 4:
        raise ValueError(f"states must have shape (n, 4), got {states.shape}")
    n = len(states)
    env = CartPoleVectorEnv(num_envs=n, max_episode_steps=max_steps)
    env.reset(seed=0)
    env.state = states.T.copy()
    obs = states.astype(np.float32)
    alive = np.ones(n, dtype=bool)
    total = np.zeros(n)
    with torch.no_grad():
        for _ in range(max_steps):
            q = forward(params, torch.as_tensor(obs)[None])[0]
            actions = q.argmax(-1).numpy().astype(np.int64)
            obs, reward, terminated, truncated, _ = env.step(actions)
            total += np.where(alive, reward, 0.0)
            alive &= ~(terminated | truncated)
            if not alive.any():
                break
    env.close()
    return total


def evaluate_run(config: TrainConfig, seeds: list[int], root: str | Path, *,
                 episodes: int = 100, grid: int = 10) -> pd.DataFrame:
    """Greedy held-out returns of every stored final network of a CartPole run: `episodes`
    episodes from CartPole's own starts and one from each cell centre of a `grid` x `grid`
    (x, theta) grid over the box. Cached beside the run (``evaluation-<hash>.parquet``).

    Columns: seed, kind (``default`` or ``grid``), x, theta, return.
    """
    from replication.envs import CartPoleAdapter
    from replication.provenance import config_hash
    from replication.store import RunStore, read_parquet, write_parquet

    if config.env != "cartpole":
        raise ValueError(f"held-out evaluation is implemented for cartpole, got {config.env!r}")
    store = RunStore.of(root, config)
    path = store.dir / f"evaluation-{config_hash({'episodes': episodes, 'grid': grid})}.parquet"
    if path.exists():
        cached = read_parquet(path)
        if set(seeds) <= set(cached["seed"]):
            return cached[cached["seed"].isin(seeds)].reset_index(drop=True)
    networks = store.networks()
    missing = sorted(set(seeds) - set(networks))
    if missing:
        raise ValueError(f"no stored network for seeds {missing} of {store.dir}")
    import gymnasium as gym

    adapter = CartPoleAdapter.from_env(gym.make("CartPole-v1"))
    cells = start_grid(adapter.low, adapter.high, grid)
    frames = []
    for seed in sorted(seeds):
        params = [networks[seed][f"p{j}"] for j in range(len(networks[seed]))]
        default = default_starts(episodes, seed)
        velocities = rng(seed, "evaluation/grid").uniform(-0.05, 0.05, size=(len(cells), 2))
        on_grid = np.c_[cells[:, 0], velocities[:, 0], cells[:, 1], velocities[:, 1]]
        both = np.r_[default, on_grid]
        returns = greedy_returns(params, both)
        frames.append(pd.DataFrame({
            "seed": np.int64(seed),
            "kind": ["default"] * episodes + ["grid"] * len(cells),
            "x": both[:, 0], "theta": both[:, 2], "return": returns,
        }))
    out = pd.concat(frames, ignore_index=True)
    write_parquet(path, out)
    return out
