"""N environments stepped side by side, one per seed, with per-sub-environment start states.

A task steps the real environments (gymnasium's vectorized CartPole, highway-env instances) and
lets the trainer reset any one sub-environment to a chosen start. Nothing of the physics is
changed: CartPole's vector step is gymnasium's arithmetic replayed in one numba loop
(`replication.fast.gymnasium.cartpole_vector_step`, tested bitwise against gymnasium's). Every sub-environment draws its
randomness from its own seed's streams, so seed ``s`` behaves the same whether it runs alone or
beside 49 others.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from replication.envs.adapters import CLASSIC_IDS, CartPoleAdapter, classic_adapter
from replication.fast.gymnasium import cartpole_vector_step
from replication.seeding import int_seed, rng

__all__ = ["Task", "CartPoleTask", "HighwayTask", "GymTask", "ClassicTask"]


class Task(Protocol):
    n: int
    obs_dim: int
    n_actions: int
    adapter: Any

    def reset(self, i: int, start: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Reset sub-env `i` (to `start`, or to the env's own start distribution when None);
        return its observation (obs_dim,) and the abstraction of the start applied."""

    def step(self, actions: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, ...]:
        """Step every active sub-env; return next observations (n, obs_dim), rewards (n,),
        terminated (n,), truncated (n,). Inactive rows are undefined."""

    def abstraction(self, i: int) -> np.ndarray:
        """The start-state abstraction of sub-env `i`'s current state (for selectors that
        observe visited states)."""


def _step_each(envs: list, actions: np.ndarray, active: np.ndarray,
               obs: np.ndarray) -> tuple[np.ndarray, ...]:
    """Step every active env of `envs` one after another; `obs` (n, obs_dim) keeps each env's
    latest observation (flattened). Returns a copy of it, rewards, terminated, truncated."""
    n = len(envs)
    reward = np.zeros(n)
    terminated = np.zeros(n, dtype=bool)
    truncated = np.zeros(n, dtype=bool)
    for i in np.flatnonzero(active):
        ob, r, term, trunc, _ = envs[i].step(int(actions[i]))
        obs[i] = np.asarray(ob, dtype=np.float32).ravel()
        reward[i], terminated[i], truncated[i] = r, term, trunc
    return obs.copy(), reward, terminated, truncated


class CartPoleTask:
    """`len(seeds)` CartPoles in gymnasium's `CartPoleVectorEnv`.

    The vector env's own auto-reset (NEXT_STEP: the step after a done returns the reset state with
    reward 0) is bypassed: the trainer resets a finished sub-env right away by setting its column
    of ``env.state`` (shape (4, n)), zeroing its step counter and clearing its done flag, so every
    step the trainer sees is a real transition. A reset draws the full state from the seed's own
    stream through `CartPoleAdapter.full_states` (CartPole's own distribution, then the start's
    (x, theta)).
    """

    n_actions = 2
    obs_dim = 4

    def __init__(self, seeds: list[int]) -> None:
        from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

        self.n = len(seeds)
        self.env = CartPoleVectorEnv(num_envs=self.n)
        self.env.reset(seed=0)  # the shared generator is never used for a start we keep
        self.adapter = CartPoleAdapter(float(self.env.x_threshold),
                                       float(self.env.theta_threshold_radians))
        self._rngs = [rng(seed, "env/cartpole") for seed in seeds]

    def reset(self, i: int, start: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        state = self.adapter.full_states(start, self._rngs[i], n=1)[0]
        self.env.state[:, i] = state
        self.env.steps[i] = 0
        self.env.prev_done[i] = False
        return state.astype(np.float32), state[[0, 2]].copy()

    def abstraction(self, i: int) -> np.ndarray:
        """(x, theta) of sub-env `i`'s current state."""
        return np.array([self.env.state[0, i], self.env.state[2, i]], dtype=np.float64)

    def step(self, actions: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, ...]:
        obs, reward, terminated, truncated, _ = cartpole_vector_step(self.env, actions)
        return obs, reward.astype(np.float64), terminated, truncated


class GymTask:
    """`len(seeds)` gymnasium envs with discrete actions (`envs`, one per seed), stepped one after
    another, their starts set by `adapter` (``reset(env, start, seed=)`` and
    ``abstraction_of(env)``, e.g. a `ClassicControlAdapter`); observations are flattened. Sub-env
    ``i`` is seeded once, at its first reset, from seed ``i``'s `stream`, so its default starts
    (and, with a chosen start, the components the start leaves alone) come from that stream."""

    def __init__(self, envs: list, adapter: Any, seeds: list[int], stream: str) -> None:
        self.n = len(seeds)
        self.envs, self.adapter = envs, adapter
        self.obs_dim = int(np.prod(self.envs[0].observation_space.shape))
        self.n_actions = int(self.envs[0].action_space.n)
        self._seeds = [int_seed(seed, stream) for seed in seeds]
        self._seeded = [False] * self.n
        self._obs = np.zeros((self.n, self.obs_dim), dtype=np.float32)

    def _first_seed(self, i: int) -> int | None:
        """Sub-env `i`'s seed at its first reset, None after (its generator goes on)."""
        seed = None if self._seeded[i] else self._seeds[i]
        self._seeded[i] = True
        return seed

    def reset(self, i: int, start: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        env, seed = self.envs[i], self._first_seed(i)
        if start is None:
            obs, _ = env.reset(seed=seed)
        else:
            obs, _ = self.adapter.reset(env, start, seed=seed)
        return np.asarray(obs, dtype=np.float32).ravel(), self.abstraction(i)

    def abstraction(self, i: int) -> np.ndarray:
        """The abstraction of sub-env `i`'s current state."""
        return self.adapter.abstraction_of(self.envs[i])

    def step(self, actions: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, ...]:
        return _step_each(self.envs, actions, active, self._obs)


class HighwayTask(GymTask):
    """`GymTask` of highway-env's start-placing subclass of `env_id` (observations (V, F)
    flattened to V * F), seeded from the ``env/highway`` streams; a start goes in as the
    ``start_state`` reset option."""

    def __init__(self, seeds: list[int], env_id: str = "highway-fast-v0",
                 config: dict | None = None) -> None:
        from replication.envs.highway import make_highway

        pairs = [make_highway(env_id, config) for _ in seeds]
        super().__init__([env for env, _ in pairs], pairs[0][1], seeds, "env/highway")

    def reset(self, i: int, start: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        options = None if start is None else {"start_state": start}
        obs, info = self.envs[i].reset(seed=self._first_seed(i), options=options)
        applied = info["start_state"] if start is not None else self.abstraction(i)
        return np.asarray(obs, dtype=np.float32).ravel(), np.asarray(applied, dtype=np.float64)

    def abstraction(self, i: int) -> np.ndarray:
        """The abstraction of sub-env `i`'s current scene (`HighwayAdapter.scene`)."""
        return self.adapter.scene(self.envs[i])


class ClassicTask(GymTask):
    """`GymTask` of a gymnasium classic-control env (`CLASSIC_IDS`: MountainCar-v0, Acrobot-v1,
    each with gymnasium's own time limit), seeded from the ``env/<name>`` streams."""

    def __init__(self, name: str, seeds: list[int]) -> None:
        import gymnasium as gym

        if name not in CLASSIC_IDS:
            raise ValueError(f"unknown classic-control env {name!r}: choose one of {sorted(CLASSIC_IDS)}")
        envs = [gym.make(CLASSIC_IDS[name]) for _ in seeds]
        super().__init__(envs, classic_adapter(name, envs[0]), seeds, f"env/{name}")
