"""Learners are plug-ins: the engine resolves ``TrainConfig.learner`` through the lockstep
`Learner` protocol, so a registered learner trains in a sweep without any change to the engine."""

import numpy as np
import pytest

import replication.experiment.lockstep as lockstep
from replication.experiment.config import CoverageConfig, TrainConfig
from replication.experiment.engine import run_sweep
from replication.experiment.results import load
from replication.seeding import rng


class RandomLearner:
    """Uniformly random actions for N seeds, each from its own stream; learns nothing."""

    epsilon = 1.0

    def __init__(self, seeds, obs_dim, n_actions, config):
        self.gens, self.n_actions, self.t = [rng(s, "random-learner") for s in seeds], n_actions, 0

    def act(self, obs, active):  # one action per seed (row of obs); inactive rows are ignored
        return np.array([g.integers(self.n_actions) for g in self.gens])

    def observe(self, obs, actions, rewards, next_obs, terminated):
        self.t += 1

    def keep(self, active):
        pass

    def learn(self, active):
        pass

    def seed_params(self, i):
        return []


@pytest.fixture
def random_learner(monkeypatch):
    monkeypatch.setitem(lockstep._LEARNERS, "random", lockstep.LearnerSpec(
        RandomLearner, lambda params, states: np.zeros((len(states), 2))))
    return "random"


def test_a_registered_learner_trains_in_a_sweep_with_apc(random_learner, tmp_path):
    configs = [TrainConfig(method=m, learner=random_learner, episodes=10, k=5, states_per_batch=60,
                           eval_every=0) for m in ("coverage", "uniform")]
    assert configs[0].hash != TrainConfig(method="coverage", episodes=10, k=5, states_per_batch=60,
                                          eval_every=0).hash
    coverage = CoverageConfig(reference_states=100, per_batch_fit_states=30)
    run_sweep(configs, [0, 1], coverage=coverage, root=tmp_path, workers=1, progress=False)
    for config in configs:
        tables = load(tmp_path, config, coverage, seeds=[0, 1])
        assert tables.episodes.groupby("seed").size().tolist() == [10, 10]
        assert set(tables.coverage["mode"]) == {"reference", "per-batch"}
        assert (tables.states["q_first_action"] == 0).all()
    # short random episodes: CartPole's random policy lasts about 20 steps
    assert tables.episodes["length"].mean() < 60


def test_unknown_learners_and_greedy_cadence_are_refused_by_name(random_learner):
    with pytest.raises(ValueError, match="unknown learner 'nope'.*'dqn', 'random'"):
        TrainConfig(learner="nope")
    with pytest.raises(ValueError, match="plays the dqn learner's networks, not 'random'"):
        TrainConfig(learner="random", eval_every=50)
    with pytest.raises(ValueError, match="registered already"):
        lockstep.register_learner("dqn", RandomLearner, None)
