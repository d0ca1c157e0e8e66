"""MountainCar-v0 and Acrobot-v1: starts applied through the adapter, real gymnasium dynamics."""

import gymnasium as gym
import numpy as np
import pytest

from replication.envs.adapters import CLASSIC_IDS, classic_adapter, make_classic
from replication.experiment.config import TrainConfig
from replication.experiment.engine import run_config
from replication.experiment.results import load
from replication.envs.registry import make_task
from replication.envs.tasks import ClassicTask

STARTS = {"mountaincar": np.array([-1.0, 0.03]), "acrobot": np.array([2.0, -1.5])}


@pytest.mark.parametrize("name", sorted(CLASSIC_IDS))
def test_start_is_the_state_and_the_next_step_is_the_envs_own(name):
    env, adapter = make_classic(name)
    obs, info = adapter.reset(env, STARTS[name], seed=7)
    state = np.array(env.unwrapped.state, dtype=np.float64)
    assert np.array_equal(state[:2], STARTS[name])
    assert np.array_equal(info["start_state"], STARTS[name])
    # an unwrapped env of the same id set by hand to the same state steps the same way
    by_hand = gym.make(CLASSIC_IDS[name]).unwrapped
    by_hand.reset(seed=0)
    by_hand.state = state.copy()
    for action in (0, 2, 1, 2) if name == "mountaincar" else (0, 2, 1, 0):
        ours = env.step(action)
        theirs = by_hand.step(action)
        assert np.array_equal(ours[0], theirs[0]) and ours[1:3] == theirs[1:3]


def test_acrobot_velocities_are_drawn_as_the_env_draws_them():
    env, adapter = make_classic("acrobot")
    adapter.reset(env, STARTS["acrobot"], seed=3)
    velocities = np.array(env.unwrapped.state[2:])
    plain = gym.make("Acrobot-v1")
    plain.reset(seed=3)
    assert np.array_equal(velocities, plain.unwrapped.state[2:])
    assert np.all(np.abs(velocities) <= 0.1)


def test_boxes_come_from_the_env_and_outside_starts_are_refused():
    car = classic_adapter("mountaincar")
    assert np.allclose(car.low, [-1.2, -0.07]) and np.allclose(car.high, [0.6, 0.07])
    assert np.allclose(classic_adapter("acrobot").high, [np.pi, np.pi])
    env, adapter = make_classic("mountaincar")
    with pytest.raises(ValueError, match="velocity=0.5"):
        adapter.reset(env, [0.0, 0.5])
    with pytest.raises(ValueError, match="unknown classic-control env"):
        classic_adapter("pendulum")


@pytest.mark.parametrize("name", sorted(CLASSIC_IDS))
def test_task_resets_to_starts_and_its_default_starts_come_from_the_seed(name):
    task = make_task(name, [4, 4, 5])
    assert isinstance(task, ClassicTask)
    defaults = [task.reset(i, None)[1] for i in range(3)]
    assert np.array_equal(defaults[0], defaults[1]) and not np.array_equal(defaults[0], defaults[2])
    obs, applied = task.reset(0, STARTS[name])
    assert np.array_equal(applied, STARTS[name]) and np.array_equal(task.abstraction(0), applied)
    nxt, reward, terminated, truncated = task.step(np.array([1, 1, 1]), np.array([True, False, False]))
    assert nxt.shape == (3, task.obs_dim) and reward[0] != 0 and reward[1] == 0


@pytest.mark.parametrize("name", sorted(CLASSIC_IDS))
def test_defaults_use_the_zoo_budget_and_store_a_greedy_table(name, tmp_path):
    config = TrainConfig.default(name, "uniform", env_steps=600, k=2, states_per_batch=100,
                                 eval_every_steps=200, eval_episodes=2)
    default = TrainConfig.default(name, "baseline")
    assert default.env_steps in (120_000, 100_000)
    assert (default.eval_every, default.eval_every_steps) == (0, 10_000)  # by steps
    run_config(config, [0, 1], coverage=None, root=tmp_path, workers=1, progress=False)
    tables = load(tmp_path, config, seeds=[0, 1])
    assert tables.episodes.groupby("seed")["steps"].max().le(600).all()
    assert set(tables.greedy["seed"]) == {0, 1} and tables.greedy["return"].lt(0).all()
    assert sorted(set(tables.greedy["steps"])) == [200, 400, 600]
