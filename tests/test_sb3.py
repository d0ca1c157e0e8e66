"""stable-baselines3 interop: the coverage callback and the start-state wrapper under SB3."""

import numpy as np
import pytest
from stable_baselines3 import DQN
from stable_baselines3.common.env_util import make_vec_env

from replication.coverage import CoverageTracker
from replication.envs.adapters import CartPoleAdapter
from replication.envs.wrappers import StartStateWrapper
from replication.envs.sb3 import CoverageCallback
from replication.starts import StartStateSelector


def test_coverage_callback_tracks_sb3_dqn():
    env = make_vec_env("CartPole-v1", n_envs=1, seed=0)
    model = DQN("MlpPolicy", env, learning_starts=50, seed=0, verbose=0)
    callback = CoverageCallback(CoverageTracker(2.0, seed=0), k=5)
    model.learn(400, callback=callback)
    history = callback.apc_history
    assert len(history) >= 2
    assert all(0 < apc <= 1 for _, _, apc in history)
    assert [e for _, e, _ in history] == sorted(e for _, e, _ in history)
    # every batch covers the states of at least k episodes of at least 8 steps each
    assert all(h.n_states >= 5 * 8 for h in callback.tracker.history)


def test_coverage_callback_checks_arguments():
    with pytest.raises(TypeError, match="CoverageTracker"):
        CoverageCallback(object())
    with pytest.raises(ValueError, match="k must be"):
        CoverageCallback(CoverageTracker(1.0), k=0)


def test_start_state_wrapper_under_sb3_training():
    selectors = []

    def wrap(env):
        adapter = CartPoleAdapter.from_env(env)
        selector = StartStateSelector(adapter.low, adapter.high, adapter.root, seed=len(selectors))
        selectors.append(selector)
        return StartStateWrapper(env, selector, adapter)

    env = make_vec_env("CartPole-v1", n_envs=2, seed=0, wrapper_class=wrap)
    model = DQN("MlpPolicy", env, learning_starts=50, seed=0, verbose=0)
    model.learn(600)
    for selector in selectors:
        scored = [p for p in selector.history if p.score is not None]
        assert len(scored) >= 5
        # starts are spread by the RRT, not CartPole's +-0.05
        assert np.abs(selector.starts[:, 0]).max() > 0.1
