"""The common greedy evaluation: every method's networks judged the same way, during training.

A method's training returns come from its own starts and its own exploration noise, so they
cannot compare learners fairly (a method whose starts are hard scores low while learning well).
Here every `replication.experiment.lockstep.Snapshots` snapshot of a seed's network (every
``TrainConfig.eval_every`` episodes, or every ``TrainConfig.eval_every_steps`` env steps, and at
the end) plays ``TrainConfig.eval_episodes`` greedy episodes (argmax Q, no learning) from the
**environment's own default start distribution**. The start of evaluation episode ``j`` of the
snapshot at training episode ``e`` of seed ``s`` comes from the stream
``(s, "greedy/starts", e, j)``, and that of a snapshot at env step ``t`` (step cadence) from
``(s, "greedy/starts-at-step", t, j)``: the same for every method at the same point, so
comparisons at a seed are paired. All snapshots of a chunk play side by side in one vector env (one sub-env per
snapshot and episode), their networks stacked like `replication.dqn.StackedDQN`'s.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
import torch

from replication.dqn import forward
from replication.seeding import int_seed, rng

__all__ = ["evaluate_snapshots", "greedy_frame", "cartpole_play", "cartpole_rollouts",
           "cartpole_returns",
           "classic_returns", "highway_returns"]


def _stack(taken: list[dict]) -> list[torch.Tensor]:
    """The snapshots' networks stacked along the seed axis (each has a leading axis of 1)."""
    return [torch.cat([t["params"][j] for t in taken]) for j in range(len(taken[0]["params"]))]


def _greedy_loop(params: list[torch.Tensor], obs: np.ndarray, n: int, step: Any,
                 visit: Any = None) -> np.ndarray:
    """Returns (S * n,) of greedy episodes from observations `obs` (S * n, d): snapshot ``s``
    acts on rows ``s * n ... s * n + n - 1``; ``step(actions, alive) -> (obs, rewards, done)``
    advances the envs until every episode is over; ``visit(obs, alive)`` (if given) sees every
    observation acted on."""
    alive, total = np.ones(len(obs), dtype=bool), np.zeros(len(obs))
    with torch.no_grad():
        while alive.any():
            if visit is not None:
                visit(obs, alive)
            q = forward(params, torch.as_tensor(obs).reshape(-1, n, obs.shape[1]))
            actions = q.argmax(-1).reshape(-1).numpy().astype(np.int64)
            obs, reward, done = step(actions, alive)
            total += np.where(alive, reward, 0.0)
            alive &= ~done
    return total


def cartpole_play(params: list[torch.Tensor], starts: np.ndarray, n: int,
                   max_steps: int = 500, visit: Any = None) -> np.ndarray:
    """Returns (S * n,) of greedy episodes: snapshot ``s`` plays rows ``s * n ... s * n + n - 1``
    of `starts` (full states, (S * n, 4)) in gymnasium's `CartPoleVectorEnv` (its time limit
    `max_steps`), stepped by `replication.fast.gymnasium.cartpole_vector_step` (its step, bit for
    bit); ``visit(obs, alive)`` sees every state acted on (`cartpole_rollouts`)."""
    from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

    from replication.fast.gymnasium import cartpole_vector_step

    env = CartPoleVectorEnv(num_envs=len(starts), max_episode_steps=max_steps)
    env.reset(seed=0)  # its own generator is never used: every start is set below
    env.state = starts.T.copy()

    def step(actions: np.ndarray, alive: np.ndarray) -> tuple:
        obs, reward, terminated, truncated, _ = cartpole_vector_step(env, actions)
        return obs, reward, terminated | truncated

    total = _greedy_loop(params, starts.astype(np.float32), n, step, visit)
    env.close()
    return total


def cartpole_rollouts(params: list[torch.Tensor], starts: np.ndarray, n: int,
                      max_steps: int = 500) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`cartpole_play`, keeping the states: (returns (S * n,), states (m, 4) float64, row (m,):
    the row of `starts` whose episode visited each state), in the order visited."""
    states: list[np.ndarray] = []
    rows: list[np.ndarray] = []

    def visit(obs: np.ndarray, alive: np.ndarray) -> None:
        states.append(np.asarray(obs, dtype=np.float64)[alive])
        rows.append(np.flatnonzero(alive))

    total = cartpole_play(params, starts, n, max_steps, visit)
    return total, np.concatenate(states), np.concatenate(rows)


def _play_envs(envs: list, params: list[torch.Tensor], seeds: list[int], n: int) -> np.ndarray:
    """Returns (S * n,) of greedy episodes of gymnasium envs `envs` (one per episode): sub-env
    ``s * n + j`` reset with the seed ``seeds[s * n + j]`` (its default start), then stepped
    greedily on its flattened float32 observation (as `replication.envs.tasks.GymTask` feeds
    training) until it terminates or truncates."""
    obs = np.stack([np.asarray(env.reset(seed=seed)[0], dtype=np.float32).ravel()
                    for env, seed in zip(envs, seeds)])

    def step(actions: np.ndarray, alive: np.ndarray) -> tuple:
        reward, done = np.zeros(len(envs)), np.zeros(len(envs), dtype=bool)
        for i in np.flatnonzero(alive):
            ob, reward[i], terminated, truncated, _ = envs[i].step(int(actions[i]))
            obs[i] = np.asarray(ob, dtype=np.float32).ravel()
            done[i] = terminated or truncated
        return obs, reward, done

    try:
        return _greedy_loop(params, obs, n, step)
    finally:
        for env in envs:
            env.close()


def _stream(t: dict, j: int) -> tuple:
    """The key of evaluation episode `j`'s start of snapshot `t` (see the module docstring)."""
    if t.get("by_steps"):
        return (t["seed"], "greedy/starts-at-step", t["steps"], j)
    return (t["seed"], "greedy/starts", t["episode"], j)


def cartpole_returns(params: list[torch.Tensor], taken: list[dict], n: int) -> np.ndarray:
    """(S * n,) greedy returns of `taken`'s S snapshots (stacked `params`) on CartPole, episode
    ``j`` of snapshot ``t`` from the full start drawn from its paired stream (`_stream`)."""
    from replication.envs.adapters import CartPoleAdapter

    adapter = CartPoleAdapter()
    starts = np.concatenate([adapter.full_states(None, rng(*_stream(t, j)), n=1)
                             for t in taken for j in range(n)])
    return cartpole_play(params, starts, n)


def classic_returns(name: str, params: list[torch.Tensor], taken: list[dict],
                    n: int) -> np.ndarray:
    """(S * n,) greedy returns on the classic-control task `name`: the env's own start draw,
    seeded from the same paired stream."""
    import gymnasium as gym

    from replication.envs.adapters import CLASSIC_IDS

    seeds = [int_seed(*_stream(t, j)) for t in taken for j in range(n)]
    return _play_envs([gym.make(CLASSIC_IDS[name]) for _ in seeds], params, seeds, n)


def highway_returns(params: list[torch.Tensor], taken: list[dict], n: int,
                    env_id: str = "highway-fast-v0") -> np.ndarray:
    """(S * n,) greedy returns on highway-env's `env_id` (our exact, start-placing subclass;
    highway-env's own start draw, seeded from the same paired stream as every env's)."""
    from replication.envs.highway import make_highway

    seeds = [int_seed(*_stream(t, j)) for t in taken for j in range(n)]
    return _play_envs([make_highway(env_id)[0] for _ in seeds], params, seeds, n)


def evaluate_snapshots(play: Any, taken: list[dict], n_episodes: int,
                       env_id: str | None = None) -> list[dict]:
    """Greedy returns of every snapshot, played by `play` (an env's ``EnvSpec.greedy``:
    `cartpole_returns`, `classic_returns` or `highway_returns`, given `env_id` where the env has
    variants; None: the env has none): one
    row per (snapshot, evaluation episode) with index (the snapshot's position in the lockstep
    run), seed, episode (the training episode of the snapshot), steps (training env steps then),
    eval (j) and return."""
    if play is None:
        raise ValueError("this env has no greedy evaluation (set eval_every=0)")
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be positive, got {n_episodes}")
    if not taken:
        return []
    extra = {} if env_id is None else {"env_id": env_id}
    returns = play(_stack(taken), taken, n_episodes, **extra)
    return [{"index": t["index"], "seed": t["seed"], "episode": t["episode"], "steps": t["steps"], "eval": j,
             "return": float(returns[s * n_episodes + j])}
            for s, t in enumerate(taken) for j in range(n_episodes)]


def greedy_frame(rows: list[dict[str, Any]]) -> pd.DataFrame:
    """The greedy table of one chunk, sorted by (seed, steps, eval) (in the episode cadence the
    same order as by episode)."""
    frame = pd.DataFrame({
        "seed": np.array([r["seed"] for r in rows], dtype=np.int64),
        "episode": np.array([r["episode"] for r in rows], dtype=np.int64),
        "steps": np.array([r["steps"] for r in rows], dtype=np.int64),
        "eval": np.array([r["eval"] for r in rows], dtype=np.int64),
        "return": np.array([r["return"] for r in rows], dtype=np.float64),
    })
    return frame.sort_values(["seed", "steps", "eval"], kind="stable").reset_index(drop=True)
