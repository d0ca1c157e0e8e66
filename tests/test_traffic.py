"""The highway scene's kernels (`replication.fast.traffic`) give the bits of the numpy
expressions they replaced, ties, infinities and NaNs included (whole trajectories:
tests/test_highway_exact.py)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from replication.fast import traffic


def _numpy_neighbours(s, on, ego, rows):
    queries, count = np.arange(len(ego)), s.shape[1]
    s_q, own = s[rows], s[rows, ego]
    on = on[rows]
    on[queries, ego] = False
    ahead, behind = on & (own[:, None] <= s_q), on & (s_q < own[:, None])
    nearest = np.where(ahead, s_q, np.inf).min(axis=1)
    ties = ahead & (s_q == nearest[:, None])
    front = np.where(ties.any(axis=1), count - 1 - np.argmax(ties[:, ::-1], axis=1), -1)
    nearest = np.where(behind, s_q, -np.inf).max(axis=1)
    ties = behind & (s_q == nearest[:, None])
    rear = np.where(ties.any(axis=1), np.argmax(ties, axis=1), -1)
    return front, rear


def _not_zero(x, eps=1e-2):
    return np.where(np.abs(x) > eps, x, np.where(x >= 0, eps, -eps))


def _numpy_accelerations(speed, wanted, s, lane_row, velocity, direction, constants, ego, front):
    comfort, comfort_min, delta, d0, tau = constants.T
    e, f = np.where(ego >= 0, ego, 0), np.where(front >= 0, front, 0)
    v = speed[e]
    acc = comfort * (1 - np.power(np.where(0 > v, 0.0, v) / np.abs(_not_zero(wanted[e])), delta))
    rows = lane_row[e]
    d = s[rows, f] - s[rows, e]
    dv_xy = velocity[e] - velocity[f]
    dv = dv_xy[:, 0] * direction[e, 0] + dv_xy[:, 1] * direction[e, 1]
    gap = d0 + v * tau + v * dv / (2 * np.sqrt(-comfort * comfort_min))
    acc = np.where(front >= 0, acc - comfort * np.power(gap / _not_zero(d), 2), acc)
    return np.where(ego >= 0, acc, 0.0)


def _scene(seed: int, lanes: int, count: int, special: bool):
    """Coordinates on a coarse grid (so that ties occur), some off their lanes; with `special`,
    some infinite or NaN."""
    rng = np.random.default_rng(seed)
    s = rng.integers(-3, 4, size=(lanes, count)).astype(np.float64) * 7.5
    if special:
        s.flat[rng.integers(s.size, size=3)] = [np.inf, -np.inf, np.nan]
    on = rng.random((lanes, count)) < 0.7
    return rng, s, on


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), lanes=st.integers(1, 5), count=st.integers(1, 30))
def test_lane_scene_is_the_numpy_expressions_on_and_off_every_lane(seed, lanes, count):
    rng = np.random.default_rng(seed)
    heading = rng.normal(scale=0.3, size=lanes)
    frames = np.stack([rng.normal(size=lanes) * 50, np.arange(lanes) * 4.0, np.cos(heading),
                       np.sin(heading), -np.sin(heading), np.cos(heading)], axis=1)
    position = np.stack([rng.uniform(-100, 600, size=count), rng.uniform(-6, 4 * lanes + 2,
                                                                         size=count)], axis=1)
    position[rng.random(count) < 0.1] = np.nan
    position[0] = frames[0, :2] + 10 * frames[0, 2:4]  # on lane 0, 10 m from its start
    width, margin = np.full(lanes, 4.0), np.full(lanes, 5.0)
    length = rng.uniform(100, 500, size=lanes)
    forbidden = rng.random(lanes) < 0.3
    s, on, reachable = traffic.lane_scene(frames, position, width, margin, length, forbidden)
    d0 = position[None, :, 0] - frames[:, 0, None]
    d1 = position[None, :, 1] - frames[:, 1, None]
    want_s = d0 * frames[:, 2, None] + d1 * frames[:, 3, None]
    lateral = np.abs(d0 * frames[:, 4, None] + d1 * frames[:, 5, None])
    w, m, ln = width[:, None], margin[:, None], length[:, None]
    want_on = (lateral <= w / 2 + 1) & (-m <= want_s) & (want_s < ln + m)
    want_reachable = (~forbidden[:, None] & (lateral <= 2 * w) & (0 <= want_s)
                      & (want_s < ln + m))
    assert s.tobytes() == want_s.tobytes()
    assert np.array_equal(on, want_on) and np.array_equal(reachable, want_reachable)
    assert on[0, 0] and s[0, 0] == pytest.approx(10)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), lanes=st.integers(1, 5), count=st.integers(1, 30),
       special=st.booleans())
def test_neighbours_are_the_numpy_expressions_including_ties_and_nans(seed, lanes, count, special):
    rng, s, on = _scene(seed, lanes, count, special)
    queries = int(rng.integers(1, 3 * count + 1))
    ego, rows = rng.integers(count, size=queries), rng.integers(lanes, size=queries)
    got = traffic.neighbours(s, on, ego, rows)
    want = _numpy_neighbours(s, on.copy(), ego, rows)
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), count=st.integers(1, 30))
def test_idm_accelerations_are_the_numpy_expressions_bit_for_bit(seed, count):
    rng = np.random.default_rng(seed)
    lanes = 4
    s = rng.normal(size=(lanes, count)) * 60
    speed = rng.normal(25, 8, size=count)
    speed[rng.random(count) < 0.1] = rng.uniform(-1e-2, 1e-2)  # not_zero's and the clip's edges
    wanted = np.where(rng.random(count) < 0.1, 0.0, rng.normal(28, 4, size=count))
    heading = rng.normal(scale=0.1, size=count)
    direction = np.stack([np.cos(heading), np.sin(heading)], axis=1)
    velocity = speed[:, None] * direction
    queries = 200 * count  # enough that a pow-taken square (one in a thousand) would show
    ego = np.where(rng.random(queries) < 0.1, -1, rng.integers(count, size=queries))
    front = np.where(rng.random(queries) < 0.2, -1, rng.integers(count, size=queries))
    lane_row = rng.integers(lanes, size=count)
    tie, e0, f0 = rng.random(queries) < 0.1, np.maximum(ego, 0), np.maximum(front, 0)
    s[lane_row[e0[tie]], f0[tie]] = s[lane_row[e0[tie]], e0[tie]]  # d = 0 reaches not_zero
    constants = np.tile([3.0, -5.0, 4.0, 10.0, 1.5], (queries, 1))
    constants[:, 0] *= rng.uniform(0.5, 2, size=queries)
    args = (speed, wanted, s, lane_row, velocity, direction, constants, ego, front)
    got, want = traffic.accelerations(*args), _numpy_accelerations(*args)
    assert got.tobytes() == want.tobytes()


def test_a_square_taken_by_pow_would_differ_from_numpys_power_of_two():
    """Why `accelerations` squares by a product: ``np.power(x, 2)`` is numpy's square, and the C
    library's ``pow(x, 2.0)`` (what ``x ** y`` compiles to for a run-time y) differs from it on
    some inputs, so the check above can tell the two apart."""
    import math

    x = np.random.default_rng(0).normal(size=20000) * 1e3
    assert np.array_equal(np.power(x, 2), x * x)
    assert any(math.pow(v, 2.0) != v * v for v in x.tolist())


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), count=st.integers(1, 30))
def test_near_pairs_are_the_numpy_pre_check(seed, count):
    rng = np.random.default_rng(seed)
    position = rng.normal(size=(count, 2)) * [40.0, 4.0]
    if count > 2:
        position[1] = np.nan
    diagonal = rng.uniform(4, 6, size=count)
    speed = rng.normal(25, 5, size=count)
    tested = rng.random((count, count)) < 0.8
    delta = position[None, :, :] - position[:, None, :]
    distance = np.sqrt((delta * delta).sum(-1))
    bound = (diagonal[:, None] + diagonal[None, :]) / 2 + speed[:, None] * 0.2
    far = distance > bound * (1 + 1e-9) + 1e-9
    want = np.stack(np.nonzero(np.triu(tested & ~far, 1)), axis=1)
    got = traffic.near_pairs(position, diagonal, speed, 0.2, tested)
    assert np.array_equal(got, want)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), lanes=st.integers(1, 5), count=st.integers(1, 30),
       nan=st.booleans())
def test_closest_lanes_are_the_numpy_argmin_and_a_nan_is_refused(seed, lanes, count, nan):
    rng = np.random.default_rng(seed)
    lane_heading = np.where(rng.random(lanes) < 0.5, 0.0, rng.normal(scale=3, size=lanes))
    frames = np.stack([rng.normal(size=lanes) * 50, np.arange(lanes) * 4.0,
                       np.cos(lane_heading), np.sin(lane_heading), -np.sin(lane_heading),
                       np.cos(lane_heading)], axis=1)
    length = rng.uniform(50, 500, size=lanes)
    position = np.stack([rng.uniform(-100, 600, size=count),
                         rng.integers(-1, lanes + 1, size=count) * 4.0], axis=1)  # ties
    heading = rng.normal(scale=4, size=count)
    if nan:
        heading[rng.integers(count)] = np.nan
    d0 = position[None, :, 0] - frames[:, 0, None]
    d1 = position[None, :, 1] - frames[:, 1, None]
    s = (d0 * frames[:, 2, None] + d1 * frames[:, 3, None]).T
    r = (d0 * frames[:, 4, None] + d1 * frames[:, 5, None]).T
    angle = np.abs(((heading[:, None] - lane_heading[None, :] + np.pi) % (2 * np.pi)) - np.pi)
    d = np.abs(r) + np.maximum(s - length[None, :], 0) + np.maximum(0 - s, 0) + 1.0 * angle
    rows, numbers = traffic.closest_lanes(frames, length, lane_heading, position, heading)
    assert numbers == (not np.isnan(d).any())
    if numbers:
        assert np.array_equal(rows, np.argmin(d, axis=1))


def _numpy_steering(frames, lane_heading, position, speed, heading, constants):
    d0, d1 = position[:, 0] - frames[:, 0], position[:, 1] - frames[:, 1]
    lateral = d0 * frames[:, 4] + d1 * frames[:, 5]
    not_zero = _not_zero(speed)
    lateral_speed_command = -constants[:, 0] * lateral
    heading_command = np.arcsin(np.clip(lateral_speed_command / not_zero, -1, 1))
    heading_ref = lane_heading + np.clip(heading_command, -np.pi / 4, np.pi / 4)
    heading_rate_command = constants[:, 1] * (((heading_ref - heading + np.pi) % (2 * np.pi))
                                              - np.pi)
    slip_angle = np.arcsin(np.clip(constants[:, 2] / 2 / not_zero * heading_rate_command, -1, 1))
    return np.clip(np.arctan(2 * np.tan(slip_angle)), -constants[:, 3], constants[:, 3])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), count=st.integers(1, 40))
def test_steering_is_the_numpy_expressions_bit_for_bit_clips_and_nans_included(seed, count):
    rng = np.random.default_rng(seed)
    lane_heading = np.where(rng.random(count) < 0.5, 0.0, rng.normal(scale=2, size=count))
    frames = np.stack([rng.normal(size=count) * 50, rng.integers(0, 4, size=count) * 4.0,
                       np.cos(lane_heading), np.sin(lane_heading), -np.sin(lane_heading),
                       np.cos(lane_heading)], axis=1)
    position = np.stack([rng.uniform(-100, 600, size=count), rng.normal(6, 6, size=count)],
                        axis=1)
    speed = np.where(rng.random(count) < 0.15, rng.uniform(-2e-2, 2e-2, size=count),
                     rng.normal(20, 10, size=count))
    heading = rng.normal(scale=1.5, size=count)
    heading[rng.random(count) < 0.05] = np.nan
    constants = np.tile([1 / 0.6 * 0.2, 1 / 0.2, 5.0, np.pi / 3], (count, 1))  # highway-env's
    constants[:, :3] *= rng.uniform(0.2, 5, size=(count, 3))  # and clip-reaching gains
    args = (frames, lane_heading, position, speed, heading, constants)
    got, want = traffic.steering(*args), _numpy_steering(*args)
    assert got.tobytes() == want.tobytes()


def test_a_road_of_the_ego_alone_acts_and_steps():
    """No other vehicle: the array act and step run on empty IDM sets (nothing to stack)."""
    import gymnasium as gym
    import highway_env  # noqa: F401

    from replication.fast.highway import _act_all, _step_all, speed_up

    env = gym.make("highway-fast-v0", config={"vehicles_count": 0}).unwrapped
    env.reset(seed=0)
    for part in ("observation", "road", "vehicles"):
        speed_up(env, part)
    assert len(env.road.vehicles) == 1
    assert _act_all(env.road) and _step_all(env.road, 0.2)
