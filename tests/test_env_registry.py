"""Environments are plug-ins: a toy gymnasium env registered in this test trains through
`run_sweep` with coverage and uniform starts and the APC pass, with no change to library code."""

import gymnasium as gym
import numpy as np
import pytest

import replication.envs.registry as registry
from replication.envs.adapters import ClassicControlAdapter
from replication.envs.tasks import GymTask
from replication.experiment.config import CoverageConfig, TrainConfig
from replication.experiment.engine import run_sweep
from replication.experiment.results import load
from replication.dqn import DQNConfig


class Walk(gym.Env):
    """A cart on a line: actions push left or right; the episode ends past |x| = 1 or after
    30 steps. Its state vector is ``state`` (position, velocity), as in classic control."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.state = self.np_random.uniform(-0.05, 0.05, 2)
        return self.state.astype(np.float32), {}

    def step(self, action):
        x, v = self.state
        v = 0.9 * v + (0.02 if action else -0.02)
        self.state = np.array([x + v, v])
        return self.state.astype(np.float32), 1.0, bool(abs(x + v) > 1), False, {}


ADAPTER = ClassicControlAdapter("Walk", ("x", "v"), (-1.0, -0.2), (1.0, 0.2), (0.0, 0.0), (0, 1))


def _make():
    return gym.wrappers.TimeLimit(Walk(), max_episode_steps=30)


@pytest.fixture
def walk(monkeypatch):
    spec = registry.EnvSpec(make=lambda env_id: (_make(), ADAPTER),
                            task=lambda seeds, env_id: GymTask([_make() for _ in seeds], ADAPTER, seeds,
                                                          "env/walk"),
                            longest_episode=30,
                            defaults=lambda method: {"eval_every": 0})
    monkeypatch.setitem(registry._ENVS, "walk", spec)
    return "walk"


def test_a_registered_env_sweeps_with_coverage_and_uniform_starts_and_apc(walk, tmp_path):
    dqn = DQNConfig(learning_starts=30, exploration_steps=100, buffer_size=500, hidden=(16,))
    configs = [TrainConfig.default(walk, m, episodes=12, k=6, states_per_batch=80, dqn=dqn)
               for m in ("coverage", "uniform")]
    coverage = CoverageConfig(reference_states=150, per_batch_fit_states=30)
    run_sweep(configs, [0, 1], coverage=coverage, root=tmp_path, workers=1, progress=False)
    for config in configs:
        tables = load(tmp_path, config, coverage, seeds=[0, 1])
        assert tables.episodes.groupby("seed").size().tolist() == [12, 12]
        starts = tables.episodes[["start_x", "start_v"]].to_numpy()
        assert ((starts >= ADAPTER.low) & (starts <= ADAPTER.high)).all()
        assert set(tables.coverage["mode"]) == {"reference", "per-batch"}
    assert tables.episodes["start_x"].std() > 0.1  # uniform starts spread over the box


def test_an_env_without_greedy_play_or_ids_says_so(walk):
    with pytest.raises(ValueError, match="'walk' has no greedy evaluation"):
        TrainConfig(env=walk, eval_every=10)
    assert (TrainConfig.default(walk, "baseline", env_id="anything").hash
            == TrainConfig.default(walk, "baseline").hash)  # it names no ids: env_id is ignored
    with pytest.raises(ValueError, match="k_steps=20 must exceed the longest walk episode"):
        TrainConfig.default(walk, "baseline", k_steps=20)
    with pytest.raises(ValueError, match="unknown env 'pong'.*'walk'"):
        TrainConfig(env="pong")
    with pytest.raises(ValueError, match="registered already"):
        registry.register_env("walk", registry.env_spec("walk"))
