"""The DESSCA start selector, run from the dessca package."""

import importlib.util

import numpy as np
import pytest

# found, not imported: importing pyswarms outside the selector's quiet-logging block would write
# report.log into the working directory
if importlib.util.find_spec("dessca") is None:
    pytest.skip("the dessca package is not installed", allow_module_level=True)

from replication.envs.adapters import CartPoleAdapter, HighwayAdapter  # noqa: E402
from replication.methods.dessca import DesscaStartSelector  # noqa: E402

BOX = CartPoleAdapter()


def selector(seed=0, **kw):
    return DesscaStartSelector(BOX.low, BOX.high, seed=seed, disc_resolution=20, **kw)


def test_it_writes_no_log_file_into_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    selector().propose()
    DesscaStartSelector(HighwayAdapter().low, HighwayAdapter().high, disc_resolution=3).propose()
    assert list(tmp_path.iterdir()) == []


def test_proposals_lie_in_the_box_and_scores_are_recorded():
    s = selector()
    for _ in range(30):
        start = s.propose()
        assert np.all(start >= BOX.low) and np.all(start <= BOX.high)
        s.observe(start[None])
        s.report(start, 7.0)
    assert all(p.score == 7.0 for p in s.history) and s.model.nb_datapoints == 30


def test_same_seed_same_starts_and_the_global_random_state_is_untouched():
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    runs = []
    for _ in range(2):
        s = DesscaStartSelector(HighwayAdapter().low, HighwayAdapter().high, seed=5,
                                disc_resolution=3, states_per_episode=5)
        for _ in range(4):
            start = s.propose()
            s.observe(np.tile(start, (10, 1)) + 1.0)
            s.report(start, 1.0)
        runs.append(s.starts)
    assert np.array_equal(runs[0], runs[1])
    assert np.array_equal(np.random.get_state()[1], before)


def test_it_prefers_regions_not_yet_visited():
    s = selector(states_per_episode=200)
    corner = BOX.low + (BOX.high - BOX.low) * np.random.default_rng(0).uniform(0, 0.3, (200, 2))
    s.observe(corner)
    proposals = np.array([s.propose() for _ in range(5)])
    unit = (proposals - BOX.low) / (BOX.high - BOX.low)
    assert np.all(np.any(unit > 0.3, axis=1)), proposals


def test_visited_states_and_scores_reach_it_in_training():
    from replication.dqn import DQNConfig
    from replication.experiment.training import train_learner
    from replication.methods import make_selectors
    from replication.experiment.config import TrainConfig
    from replication.envs.tasks import CartPoleTask

    task = CartPoleTask([0, 1])
    selectors = make_selectors(TrainConfig(method="dessca"), task.adapter, [0, 1])
    result, _, _ = train_learner(task, [0, 1], 6, DQNConfig(hidden=(8,), learning_starts=10**6), k=3,
                          states_per_batch=50, selectors=selectors)
    for i, s in enumerate(selectors):
        fed = sum(min(e["length"], s.states_per_episode) for e in result.episodes
                  if e["index"] == i)
        assert len(s.history) == 6 and all(p.score is not None for p in s.history)
        assert s.model.nb_datapoints == fed
