"""Random-policy samples of an environment: the reference sample of APC, and whole episodes."""

from __future__ import annotations

import copy
import itertools
from typing import Iterator

import gymnasium as gym
import numpy as np

from replication.envs.adapters import StartStateAdapter
from replication.seeding import int_seed
from replication.starts import UniformStartSelector
from replication.validation import check_int
from replication.envs.wrappers import StartStateWrapper

__all__ = ["random_rollout_states", "random_policy_episodes", "random_policy_returns"]


def _seeded_actions(env: gym.Env, seed: int, name: str) -> gym.Space:
    """A private copy of `env`'s action space, seeded from `seed`'s stream `name`, to sample the
    random policy from. Not the env's own: highway-env builds a new, unseeded action space at
    every ``reset``, so seeding ``env.action_space`` once made every episode after the first
    draw unseeded actions (measured: two reference samples with the same seed differed, in one
    process and across processes). For envs that keep their space (gymnasium's classic
    control) the samples are the same as from the seeded own space."""
    space = copy.deepcopy(env.action_space)
    space.seed(int_seed(seed, name))
    return space


def _random_steps(env: gym.Env, actions: gym.Space, seed: int) -> Iterator[tuple]:
    """The random policy's steps of `env`, reset first with `seed` and again after every episode:
    yields (the observation acted on, the reward, whether the episode ended there)."""
    obs, _ = env.reset(seed=seed)
    while True:
        next_obs, reward, terminated, truncated, _ = env.step(actions.sample())
        done = bool(terminated or truncated)
        yield np.asarray(obs, dtype=np.float64).ravel(), float(reward), done
        obs = env.reset()[0] if done else next_obs


def random_rollout_states(
    env: gym.Env, adapter: StartStateAdapter | None, n_states: int, seed: int
) -> np.ndarray:
    """`n_states` observations (n, obs_dim) of random-policy rollouts whose starts are drawn
    uniformly over the adapter's whole box (``adapter=None``: the env's own starts)."""
    check_int(n_states, "n_states", minimum=1)
    wrapped = env
    if adapter is not None:
        selector = UniformStartSelector(adapter.low, adapter.high,
                                        seed=int_seed(seed, "reference/starts"))
        wrapped = StartStateWrapper(env, selector, adapter)
    steps = _random_steps(wrapped, _seeded_actions(wrapped, seed, "reference/actions"),
                          int_seed(seed, "reference/env"))
    return np.asarray([obs for obs, _, _ in itertools.islice(steps, n_states)])


def _episodes(env: gym.Env, episodes: int, seed: int) -> Iterator[list[tuple]]:
    """`episodes` random-policy episodes of `env`, each a list of `_random_steps` tuples."""
    check_int(episodes, "episodes", minimum=1)
    steps = _random_steps(env, _seeded_actions(env, seed, "random-policy/actions"),
                          int_seed(seed, "random-policy/env"))
    for _ in range(episodes):
        episode = []
        for step in steps:
            episode.append(step)
            if step[2]:
                break
        yield episode


def random_policy_episodes(env: gym.Env, episodes: int, seed: int) -> list[np.ndarray]:
    """Observations of `episodes` random-policy episodes of `env` (wrapped or not), one array
    (T_i, obs_dim) per episode; the env is reset with a seed drawn from `seed`'s streams."""
    return [np.asarray([obs for obs, _, _ in e]) for e in _episodes(env, episodes, seed)]


def random_policy_returns(env: gym.Env, episodes: int, seed: int) -> np.ndarray:
    """Returns (episodes,) of the uniform random policy from the env's own starts: the floor a
    learner must clear to have learned anything."""
    return np.asarray([sum(r for _, r, _ in e) for e in _episodes(env, episodes, seed)])
