"""Tests of the adapters, the start-placing highway-env subclasses, the wrapper and the rollouts:
start states applied to the real CartPole and highway-env."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

from replication.envs.adapters import CartPoleAdapter, make_cartpole
from replication.envs.highway import make_highway, repair_spacing
from replication.envs.rollouts import random_rollout_states
from replication.envs.wrappers import StartStateWrapper
from replication.starts import StartStateSelector, UniformStartSelector


@pytest.fixture
def cartpole():
    env, adapter = make_cartpole()
    yield env, adapter
    env.close()


@pytest.fixture(scope="module")
def highway():
    env, adapter = make_highway("highway-fast-v0")
    yield env, adapter
    env.close()


def coverage_wrapper(env, adapter, seed=0):
    selector = StartStateSelector(adapter.low, adapter.high, adapter.root, step=0.1, sigma=0.02,
                                  seed=seed)
    return StartStateWrapper(env, selector, adapter)


# ----------------------------------------------------------------------------- CartPole


def test_cartpole_box_comes_from_the_env(cartpole):
    env, adapter = cartpole
    assert np.allclose(adapter.high, [env.unwrapped.x_threshold,
                                      env.unwrapped.theta_threshold_radians])
    assert np.allclose(adapter.low, -adapter.high)


def test_cartpole_start_is_applied_and_evolves(cartpole):
    env, adapter = cartpole
    obs, info = adapter.reset(env, [1.5, -0.1], seed=3)
    assert obs[0] == pytest.approx(1.5) and obs[2] == pytest.approx(-0.1)
    assert np.all(np.abs(obs[[1, 3]]) <= 0.05)  # velocities as CartPole draws them
    assert np.array_equal(obs, np.array(env.unwrapped.state, dtype=np.float32))
    tau = env.unwrapped.tau
    nxt, *_ = env.step(1)
    # explicit Euler: the next position follows from the state that was set
    assert nxt[0] == pytest.approx(obs[0] + tau * obs[1], abs=1e-6)
    assert nxt[2] == pytest.approx(obs[2] + tau * obs[3], abs=1e-6)


def test_cartpole_start_outside_the_box_raises(cartpole):
    env, adapter = cartpole
    with pytest.raises(ValueError, match="theta=0.5"):
        adapter.reset(env, [0.0, 0.5])
    with pytest.raises(ValueError, match="shape"):
        adapter.reset(env, [0.0, 0.1, 0.0])


# ----------------------------------------------------------------------------- highway


@settings(max_examples=100, deadline=None)
@given(
    dx=st.lists(st.floats(-10, 100), min_size=1, max_size=6),
    seed=st.integers(0, 10_000),
)
def test_repair_spacing_keeps_gaps_and_order(dx, seed):
    lanes = np.random.default_rng(seed).integers(0, 3, size=len(dx))
    out = repair_spacing(dx, lanes, ego_lane=1, min_gap=7.5)
    for lane in range(3):
        xs = np.sort(np.r_[out[lanes == lane], [0.0] if lane == 1 else []])
        assert np.all(np.diff(xs) >= 7.5 - 1e-9)
        before = np.asarray(dx)[lanes == lane]
        assert np.array_equal(np.argsort(before, kind="stable"),
                              np.argsort(out[lanes == lane], kind="stable"))
    # feasible requests are left alone
    assert np.array_equal(repair_spacing(out, lanes, 1, 7.5), out)


def test_highway_box_comes_from_the_config(highway):
    env, adapter = highway
    cfg = env.unwrapped.config
    assert adapter.vehicles == env.unwrapped.observation_type.vehicles_count == 5
    assert adapter.lanes == cfg["lanes_count"]
    assert len(adapter.names) == len(adapter.low) == 2 * adapter.vehicles - 1
    assert np.all(adapter.low < adapter.high)
    assert np.all((adapter.root >= adapter.low) & (adapter.root <= adapter.high))


def test_highway_vehicles_sit_where_requested(highway):
    env, adapter = highway
    start = np.array([0.2, 30.0, 0.0, 12.0, 1.0, 55.0, 2.0, 80.0, 1.6])
    obs, info = adapter.reset(env, start, seed=1)
    u = env.unwrapped
    ego, others = u.road.vehicles[0], u.road.vehicles[1:adapter.vehicles]
    assert u.vehicle is ego and ego.lane_index[2] == 0
    lanes = [0, 1, 2, 2]
    for vehicle, dx, lane in zip(others, start[1::2], lanes):
        assert vehicle.position[0] - ego.position[0] == pytest.approx(dx)
        assert vehicle.lane_index[2] == lane
        assert vehicle.position[1] == pytest.approx(lane * 4.0)
    assert not any(v.crashed for v in u.road.vehicles)
    assert np.allclose(info["start_state"], [0, 30, 0, 12, 1, 55, 2, 80, 2])
    # the observation lists the placed vehicles, nearest first (x / 200 m, y / 12 m)
    order = np.argsort(np.abs(start[1::2]))
    assert np.allclose(obs[1:, 1], start[1::2][order] / 200, atol=1e-6)
    assert np.allclose(obs[1:, 2], (np.array(lanes)[order] - 0) * 4.0 / 12, atol=1e-6)
    # the remaining traffic starts ahead of every placed vehicle
    rest = u.road.vehicles[adapter.vehicles:]
    assert len(rest) == u.config["vehicles_count"] - (adapter.vehicles - 1)
    assert min(v.position[0] for v in rest) > max(v.position[0] for v in others)


def test_highway_infeasible_gap_is_repaired(highway):
    env, adapter = highway
    # two vehicles 2 m apart in the ego's lane, one of them 3 m ahead of the ego
    start = np.array([1.0, 3.0, 1.0, 5.0, 1.0, 40.0, 0.0, 60.0, 2.0])
    _, info = adapter.reset(env, start, seed=2)
    applied = info["start_state"]
    assert applied[1] == pytest.approx(15.0) and applied[3] == pytest.approx(30.0)
    assert not any(v.crashed for v in env.unwrapped.road.vehicles)
    for _ in range(3):
        env.step(4)  # SLOWER: the repaired gap leaves the ego room to brake
    assert not env.unwrapped.vehicle.crashed


def test_highway_start_outside_the_box_raises(highway):
    env, adapter = highway
    bad = adapter.root.copy()
    bad[1] = 500.0
    with pytest.raises(ValueError, match="v1_dx=500"):
        adapter.reset(env, bad)
    with pytest.raises(ValueError, match="shape"):
        env.reset(options={"start_state": [1.0, 2.0]})


def test_highway_without_a_start_is_highway_env(highway):
    env, _ = highway
    reference = gym.make("highway-fast-v0")
    ours, _ = env.reset(seed=11)
    theirs, _ = reference.reset(seed=11)
    assert np.array_equal(ours, theirs)
    reference.close()


def test_registered_highway_subclass_passes_check_env():
    env, _ = make_highway("highway-fast-v0")
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_highway_wrapper_reports_returns(highway):
    env, adapter = highway
    wrapped = coverage_wrapper(env, adapter, seed=4)
    _, info = wrapped.reset(seed=0)
    assert info["start_source"] == "selector"
    total, done = 0.0, False
    while not done:
        _, r, term, trunc, step_info = wrapped.step(0)  # keep changing lane left
        total += r
        done = term or trunc
    assert wrapped.selector.history[0].score == pytest.approx(total)


# ----------------------------------------------------------------------------- the wrapper


def play(wrapped, episodes, seed=0):
    returns = []
    wrapped.reset(seed=seed)
    total = 0.0
    while len(returns) < episodes:
        _, r, term, trunc, _ = wrapped.step(wrapped.action_space.sample())
        total += r
        if term or trunc:
            returns.append(total)
            total = 0.0
            wrapped.reset()
    return returns


def test_reported_scores_equal_gymnasium_episode_returns(cartpole):
    env, adapter = cartpole
    stats = gym.wrappers.RecordEpisodeStatistics(env)
    wrapped = coverage_wrapper(stats, adapter)
    wrapped.action_space.seed(0)
    returns = []
    wrapped.reset(seed=0)
    while len(returns) < 20:
        _, _, term, trunc, info = wrapped.step(wrapped.action_space.sample())
        if term or trunc:
            returns.append(info["episode"]["r"])
            wrapped.reset()
    scores = [p.score for p in wrapped.selector.history[:20]]
    assert scores == pytest.approx(returns)


def test_each_reset_advances_the_selector(cartpole):
    env, adapter = cartpole
    wrapped = coverage_wrapper(env, adapter)
    a, _ = wrapped.reset(seed=123)
    b, _ = wrapped.reset(seed=123)
    assert not np.allclose(a[[0, 2]], b[[0, 2]])
    assert len(wrapped.selector.history) == 2


def test_explicit_start_is_applied_and_not_reported(cartpole):
    env, adapter = cartpole
    wrapped = coverage_wrapper(env, adapter)
    obs, info = wrapped.reset(seed=0, options={"start_state": [0.5, 0.05]})
    assert info["start_source"] == "explicit" and obs[0] == pytest.approx(0.5)
    assert wrapped.selector.history == []
    done = False
    while not done:
        *_, term, trunc, _ = wrapped.step(0)
        done = term or trunc
    assert wrapped.selector.history == []


def test_wrapped_env_keeps_the_gymnasium_api(cartpole):
    env, adapter = cartpole
    wrapped = gym.wrappers.PassiveEnvChecker(coverage_wrapper(env, adapter))
    assert wrapped.observation_space == env.observation_space
    assert wrapped.action_space == env.action_space
    obs, info = wrapped.reset(seed=0)
    assert obs in wrapped.observation_space and isinstance(info, dict)
    out = wrapped.step(wrapped.action_space.sample())
    assert len(out) == 5 and isinstance(out[2], bool) and isinstance(out[3], bool)


def test_selector_and_adapter_boxes_must_agree(cartpole):
    env, adapter = cartpole
    with pytest.raises(ValueError, match="differs"):
        StartStateWrapper(env, UniformStartSelector([-1, -0.1], [1, 0.1]), adapter)
    with pytest.raises(TypeError, match="propose"):
        StartStateWrapper(env, object(), adapter)


def test_gymnasium_vector_env_autoreset_selects():
    def make():
        env, adapter = make_cartpole()
        return coverage_wrapper(env, adapter)

    vec = gym.vector.SyncVectorEnv([make, make])
    vec.reset(seed=0)
    for _ in range(300):
        vec.step(vec.action_space.sample())
    for sub in vec.envs:
        history = sub.selector.history
        assert len(history) > 3
        assert all(p.score is not None for p in history[:-1])
    vec.close()


def test_sb3_vecenv_autoreset_selects():
    from stable_baselines3.common.env_util import make_vec_env

    selectors = []

    def wrap(env):
        adapter = CartPoleAdapter.from_env(env)
        wrapped = coverage_wrapper(env, adapter)
        selectors.append(wrapped.selector)
        return wrapped

    vec = make_vec_env("CartPole-v1", n_envs=2, seed=0, wrapper_class=wrap)
    vec.reset()
    for _ in range(300):
        vec.step(np.array([vec.action_space.sample() for _ in range(2)]))
    for selector in selectors:
        assert len(selector.history) > 3
        assert all(p.score is not None for p in selector.history[:-1])
    vec.close()


def test_random_rollout_states_are_seeded(cartpole):
    env, adapter = cartpole
    a = random_rollout_states(env, adapter, 300, seed=1)
    b = random_rollout_states(env, adapter, 300, seed=1)
    c = random_rollout_states(env, adapter, 300, seed=2)
    assert a.shape == (300, 4) and np.array_equal(a, b) and not np.array_equal(a, c)
    # starts spread over the box: positions far from CartPole's default +-0.05
    assert np.abs(a[:, 0]).max() > 1.0


def test_highway_frames_are_drawn_and_differ():
    from replication.envs.highway import render_highway_start

    _, adapter = make_highway()
    default = render_highway_start(seed=0)
    start = adapter.root.copy()
    start[1:5] = [15.0, 1.0, 40.0, 0.0]
    placed = render_highway_start(start=start, seed=0)
    assert default.shape == placed.shape and default.shape[2] == 3
    assert default.std() > 5 and placed.std() > 5  # not blank
    assert np.abs(default.astype(int) - placed).sum() > 0


def test_highway_random_rollouts_repeat_with_the_same_seed_although_its_action_space_is_rebuilt():
    env, adapter = make_highway("highway-fast-v0", {"duration": 3})
    space = env.action_space
    env.reset(seed=0)
    assert env.action_space is not space  # highway-env builds a new, unseeded one at every reset
    for box in (None, adapter):
        a = random_rollout_states(env, box, 60, seed=1)  # several episodes of at most 3 steps
        b = random_rollout_states(env, box, 60, seed=1)
        assert np.array_equal(a, b)


def test_cartpole_random_rollouts_are_those_of_its_own_seeded_action_space():
    """For an env that keeps its action space, sampling a private seeded copy draws the actions
    the env's own seeded space drew, so CartPole's reference samples are unchanged."""
    from replication.seeding import int_seed

    env, _ = make_cartpole()
    new = random_rollout_states(env, None, 400, seed=3)
    env.action_space.seed(int_seed(3, "reference/actions"))
    old, (obs, _) = [], env.reset(seed=int_seed(3, "reference/env"))
    while len(old) < 400:
        old.append(np.asarray(obs, dtype=np.float64).ravel())
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()
    assert np.array_equal(new, np.asarray(old))


def _twin_cartpoles(n, seed):
    from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

    envs = [CartPoleVectorEnv(num_envs=n, max_episode_steps=60) for _ in range(2)]
    for env in envs:
        env.reset(seed=seed)
    return envs


def _assert_same_cartpoles(ours, theirs):
    assert np.array_equal(ours.state, theirs.state) and ours.state.dtype == theirs.state.dtype
    assert np.array_equal(ours.steps, theirs.steps) and ours.steps.dtype == theirs.steps.dtype
    assert np.array_equal(ours.prev_done, theirs.prev_done)


def test_cartpole_vector_step_is_gymnasiums_bit_for_bit():
    # 64 envs x 3000 steps from starts spread over the whole box (near every threshold), some
    # envs reset by hand as the trainer does, the others left to gymnasium's auto-reset
    from replication.fast.gymnasium import cartpole_vector_step

    ours, theirs = _twin_cartpoles(64, 3)
    r = np.random.default_rng(0)
    for t in range(3000):
        if t % 7 == 0:
            rows = r.choice(64, size=8, replace=False)
            start = r.uniform([-2.4, -3, -0.21, -3], [2.4, 3, 0.21, 3], size=(8, 4)).T
            for env in (ours, theirs):
                env.state[:, rows], env.steps[rows], env.prev_done[rows] = start, 0, False
        action = r.integers(0, 2, size=64)
        got, want = cartpole_vector_step(ours, action), theirs.step(action)
        for a, b in zip(got[:4], want[:4]):
            assert a.dtype == b.dtype and np.array_equal(a, b)
        _assert_same_cartpoles(ours, theirs)
    assert theirs.np_random.random() == ours.np_random.random()  # the same auto-reset draws


def test_cartpole_vector_step_rejects_what_gymnasium_would():
    from replication.fast.gymnasium import cartpole_vector_step

    ours, _ = _twin_cartpoles(4, 0)
    with pytest.raises(ValueError, match="zeros and ones"):
        cartpole_vector_step(ours, np.array([0, 1, 2, 0]))
    with pytest.raises(ValueError, match="4 zeros and ones"):
        cartpole_vector_step(ours, np.array([0, 1]))
    ours.kinematics_integrator = "semi-implicit euler"
    with pytest.raises(ValueError, match="Euler"):
        cartpole_vector_step(ours, np.zeros(4, dtype=np.int64))
