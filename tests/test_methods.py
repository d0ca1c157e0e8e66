"""Start methods are plug-ins: each owns its parameters, and a new one joins by registering."""

from dataclasses import dataclass

import numpy as np
import pytest

import replication.methods as methods
from replication.experiment.config import CoverageConfig, TrainConfig, apply_overrides
from replication.experiment.engine import run_sweep
from replication.experiment.results import load
from replication.dqn import DQNConfig
from replication.methods import CoverageParams, NoParams
from replication.seeding import rng
from replication.starts import Proposal


@dataclass(frozen=True)
class EdgeParams:
    """Start every episode at `fraction` of the way across the box, in every dimension."""

    fraction: float = 0.9


class EdgeSelector:
    """Proposes one fixed point of the box, jittered by a seeded draw (a `StartSelector`)."""

    def __init__(self, low, high, fraction, seed):
        self.low, self.high, self.history = np.asarray(low), np.asarray(high), []
        self.point = self.low + fraction * (self.high - self.low)
        self.rng, self.scale = rng(seed, "edge"), 1e-3 * (self.high - self.low)

    def propose(self):
        start = self.point + self.scale * self.rng.uniform(-1, 1, self.point.shape)
        self.history.append(Proposal(start, explored=False, epsilon=0.0))
        return start

    def report(self, start, score):
        self.history[-1].score = score


def _edge(params, adapter, seeds):
    return [EdgeSelector(adapter.low, adapter.high, params.fraction, seed) for seed in seeds]


@pytest.fixture
def edge(monkeypatch):
    monkeypatch.setitem(methods._REGISTRY, "edge", methods.Method(_edge, EdgeParams))
    yield "edge"


def test_each_method_owns_its_parameters():
    assert TrainConfig(method="coverage").starts == CoverageParams()
    assert TrainConfig(method="uniform").starts == NoParams()
    with pytest.raises(ValueError, match="not the parameters of method 'uniform'"):
        TrainConfig(method="uniform", starts=CoverageParams())
    with pytest.raises(ValueError, match="epsilon_decay must lie in"):
        CoverageParams(epsilon_decay=0)
    assert TrainConfig.default("highway", "coverage").starts.rrt_step == 0.5


def test_a_registered_method_with_new_parameters_runs_a_sweep(edge, tmp_path):
    dqn = DQNConfig(learning_starts=30, exploration_steps=100, buffer_size=500, hidden=(16,))
    config = apply_overrides(TrainConfig(method=edge, episodes=8, k=4, states_per_batch=50,
                                         dqn=dqn, eval_every=0), ["starts.fraction=0.8"])
    assert config.starts == EdgeParams(0.8)
    assert config.hash != TrainConfig(method=edge, episodes=8, k=4, states_per_batch=50, dqn=dqn,
                                      eval_every=0).hash
    coverage = CoverageConfig(reference_states=60, per_batch_fit_states=20, reference="pooled",
                              pooled_methods=(edge, "uniform"))
    uniform = TrainConfig(method="uniform", episodes=8, k=4, states_per_batch=50, dqn=dqn,
                          eval_every=0)
    run_sweep([config, uniform], [0, 1], coverage=coverage, root=tmp_path, workers=1,
              progress=False)
    tables = load(tmp_path, config, coverage, seeds=[0, 1])
    low, high = np.array([-2.4, -0.2095]), np.array([2.4, 0.2095])  # CartPole's start box
    edge_start = low + 0.8 * (high - low)
    assert np.allclose(tables.episodes[["start_x", "start_theta"]], edge_start, atol=0.01)
    assert tables.coverage["apc"].notna().any()


def test_a_method_is_registered_once_and_unknown_ones_are_named(edge):
    with pytest.raises(ValueError, match="registered already"):
        methods.register("edge", _edge, EdgeParams)
    with pytest.raises(ValueError, match="unknown method 'nope'.*'edge'"):
        TrainConfig(method="nope")
