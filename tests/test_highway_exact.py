"""The fast highway subclasses (`IndexedRoad`, `FastKinematicObservation`, `FAST_VEHICLES`) change
no trajectory: same seed and same actions give the same observations, rewards and terminations as
highway-env's own ``highway-fast-v0`` and ``highway-v0``."""

import gymnasium as gym
import highway_env  # noqa: F401  (registers highway-env's ids)
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from replication.envs.highway import make_highway
from replication.fast.highway import FAST_VEHICLES, FastKinematicObservation, IndexedRoad


def _same_trajectories(env_id: str, episodes: int, config: dict, all_fast: bool = True,
                       actions: np.ndarray | None = None, prepare=None,
                       ends: list | None = None) -> int:
    """Steps both envs through `episodes` episodes (reset seeds 0, 1, ...) on the same `actions`
    (default: random meta-actions), asserting every observation, reward and flag equal.
    `prepare(env)`, if given, edits both envs' scenes alike after each reset; `ends`, if given,
    collects each episode's last ``(crashed, on_road)`` of our ego."""
    theirs = gym.make(env_id, config=config)
    ours, _ = make_highway(env_id, config)
    if actions is None:
        actions = np.random.default_rng(1).integers(5, size=10**5)
    steps = 0
    for episode in range(episodes):
        o_theirs, _ = theirs.reset(seed=episode)
        o_ours, _ = ours.reset(seed=episode)
        if prepare is not None:
            prepare(theirs.unwrapped)
            prepare(ours.unwrapped)
        assert np.array_equal(o_theirs, o_ours), episode
        done = False
        while not done:
            a = actions[steps]
            a = int(a) if a.ndim == 0 else a
            t = theirs.step(a)
            o = ours.step(a)
            steps += 1
            assert np.array_equal(t[0], o[0]), (episode, steps)
            assert (t[1], t[2], t[3]) == (o[1], o[2], o[3]), (episode, steps)
            done = t[2] or t[3]
        if ends is not None:
            ends.append((ours.unwrapped.vehicle.crashed, ours.unwrapped.vehicle.on_road))
    assert isinstance(ours.unwrapped.road, IndexedRoad)
    fast = set(FAST_VEHICLES.values())
    assert all(type(v) in fast for v in ours.unwrapped.road.vehicles) or not all_fast
    assert type(ours.unwrapped.observation_type) is FastKinematicObservation
    return steps


LONG = {"highway-fast-v0": 5, "highway-v0": 1}
"""Episode durations of the 200-episode comparisons: short episodes keep the test quick; each
reset builds a new traffic scene, and random actions change lanes and crash."""


@pytest.fixture(scope="module")
def two_hundred_episodes():
    """env id -> the steps `_same_trajectories` compared over 200 episodes, or its error; the
    envs side by side, each in a process of its own."""
    import os
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    with ProcessPoolExecutor(max_workers=min(len(LONG), os.cpu_count() or 1),
                             mp_context=get_context("spawn")) as pool:
        futures = {env_id: pool.submit(_same_trajectories, env_id, 200, {"duration": duration})
                   for env_id, duration in LONG.items()}
        return {env_id: f.exception() or f.result() for env_id, f in futures.items()}


@pytest.mark.parametrize("env_id", sorted(LONG))
def test_200_episodes_are_identical_to_highway_envs_own(env_id, two_hundred_episodes):
    steps = two_hundred_episodes[env_id]
    if isinstance(steps, BaseException):
        raise steps
    assert steps >= 200


def test_other_observation_features_fall_back_to_highway_envs_code():
    config = {"duration": 3, "observation": {"type": "Kinematics",
                                             "features": ["presence", "x", "y", "cos_h", "sin_h"]}}
    assert _same_trajectories("highway-fast-v0", 5, config) > 0


def test_collision_pre_check_keeps_every_pair_the_exact_check_could_keep():
    """`_near_pairs` drops a pair only where highway-env's own spherical pre-check returns
    "apart": pairs placed at the bound itself, an ulp inside and outside, are all kept."""
    from highway_env.vehicle.kinematics import Vehicle

    from replication.fast.highway import _near_pairs

    env, _ = make_highway("highway-fast-v0")
    env.reset(seed=0)
    road = env.unwrapped.road
    rng = np.random.default_rng(3)
    for _ in range(200):
        a = Vehicle(road, rng.normal(size=2) * 50, speed=float(rng.uniform(0, 30)))
        bound = (a.diagonal + a.diagonal) / 2 + a.speed * 0.1
        angle = rng.uniform(0, 2 * np.pi)
        for scale in (np.nextafter(1, 0), 1.0, np.nextafter(1, 2), 1.5):
            b = Vehicle(road, a.position + scale * bound * np.array([np.cos(angle), np.sin(angle)]))
            apart = np.linalg.norm(b.position - a.position) > bound  # highway-env's own test
            near = _near_pairs([a, b], 0.1)
            assert near[0] == [1] or apart, (scale, near)
            if scale == 1.5:
                assert near[0] == []


def test_cached_direction_and_velocity_follow_heading_and_speed_and_are_read_only():
    env, _ = make_highway("highway-fast-v0")
    env.reset(seed=0)
    vehicle = env.unwrapped.road.vehicles[1]
    for heading, speed in ((0.1, 20.0), (0.1, 25.0), (-0.0, 25.0), (0.3, 0.0)):
        vehicle.heading, vehicle.speed = heading, speed
        direction = np.array([np.cos(heading), np.sin(heading)])
        assert np.array_equal(vehicle.direction, direction)
        assert np.signbit(vehicle.direction[1]) == np.signbit(direction[1])
        assert np.array_equal(vehicle.velocity, speed * direction)
    with pytest.raises(ValueError):
        vehicle.velocity[0] = 1.0


def _lanes_and_positions(seed: int, count: int = 200):
    from highway_env.road.lane import StraightLane

    r = np.random.default_rng(seed)
    for _ in range(count):
        start = r.integers(-50, 50, 2) if r.random() < 0.3 else r.normal(scale=100, size=2)
        end = start + r.normal(scale=300, size=2)
        yield StraightLane(start, end), r.normal(scale=400, size=2)


def _memo_lane(lane) -> None:
    """Make `lane` a `MemoStraightLane` as our envs do, through a one-lane network."""
    from highway_env.road.road import RoadNetwork

    from replication.fast import highway

    network = RoadNetwork()
    network.add_lane("a", "b", lane)
    highway._memo_lanes(network)


def test_lane_coordinates_in_python_floats_are_numpys():
    from highway_env.road.lane import StraightLane

    from replication.fast import highway

    assert highway._dot_is_plain()  # the pinned OpenBLAS kernel
    for lane, position in _lanes_and_positions(0):
        expected = StraightLane.local_coordinates(lane, position)
        _memo_lane(lane)
        assert lane._frame is not None
        assert lane.local_coordinates(position) == expected
        assert lane.local_coordinates(position) == expected  # remembered


def _fused_dot(a, b):
    """A 2-vector dot product that fuses the second product, as some BLAS kernels do."""
    from fractions import Fraction

    first = float(a[0]) * float(b[0])
    return float(Fraction(float(a[1])) * Fraction(float(b[1])) + Fraction(first))


def test_a_dot_product_that_rounds_otherwise_keeps_highway_envs_own_code(monkeypatch):
    from highway_env.road.lane import StraightLane

    from replication.fast import highway

    monkeypatch.setattr(highway.np, "dot", _fused_dot)
    highway._dot_is_plain.cache_clear()
    try:
        assert not highway._dot_is_plain()
        lane, position = next(_lanes_and_positions(1))
        _memo_lane(lane)
        assert lane._frame is None
        assert lane.local_coordinates(position) == StraightLane.local_coordinates(lane, position)
    finally:
        highway._dot_is_plain.cache_clear()


_BEHAVIOURS = ["highway_env.vehicle.behavior.IDMVehicle",
               "highway_env.vehicle.behavior.AggressiveVehicle",
               "highway_env.vehicle.behavior.DefensiveVehicle",
               "highway_env.vehicle.behavior.LinearVehicle"]


@settings(max_examples=10, deadline=None)
@given(lanes=st.integers(2, 5), vehicles=st.integers(4, 30), density=st.floats(0.5, 2.0),
       behaviour=st.sampled_from(_BEHAVIOURS), policy=st.sampled_from([1, 2]),
       simulation=st.sampled_from([5, 10, 15]), absolute=st.booleans(), normalize=st.booleans(),
       env_id=st.sampled_from(["highway-fast-v0", "highway-v0"]))
def test_random_traffic_configs_are_identical_to_highway_envs_own(
        lanes, vehicles, density, behaviour, policy, simulation, absolute, normalize, env_id):
    """Lanes, traffic, behaviour classes, frequencies and observation flags drawn at random
    (the observation keeps its default features, which the adapter places starts in)."""
    config = {"lanes_count": lanes, "vehicles_count": vehicles, "vehicles_density": density,
              "other_vehicles_type": behaviour, "policy_frequency": policy,
              "simulation_frequency": simulation, "duration": 6,
              "observation": {"type": "Kinematics", "absolute": absolute,
                              "normalize": normalize}}
    assert _same_trajectories(env_id, 3, config, all_fast=behaviour.endswith("IDMVehicle")) > 0


@settings(max_examples=6, deadline=None)
@given(axes=st.sampled_from([(True, True), (True, False), (False, True)]), clip=st.booleans(),
       behaviour=st.sampled_from(_BEHAVIOURS), seed=st.integers(0, 2**16),
       env_id=st.sampled_from(["highway-fast-v0", "highway-v0"]))
def test_continuous_actions_are_identical_to_highway_envs_own(axes, clip, behaviour, seed, env_id):
    """highway-env's ``ContinuousAction`` (throttle and/or steering in [-1, 1], clipped or not)
    drives a plain kinematic ego (not one of ours) among our fast traffic."""
    longitudinal, lateral = axes
    config = {"duration": 4, "other_vehicles_type": behaviour,
              "action": {"type": "ContinuousAction", "longitudinal": longitudinal,
                         "lateral": lateral, "clip": clip}}
    actions = np.random.default_rng(seed).uniform(-1, 1, size=(10**4, longitudinal + lateral))
    assert _same_trajectories(env_id, 2, config, all_fast=False, actions=actions) > 0


def test_the_road_steps_every_vehicle_at_once_where_it_applies_and_falls_back_elsewhere(
        monkeypatch):
    """`_step_all` and `_act_all` run on every simulation step of ``highway-fast-v0`` (the
    trajectories still highway-env's own); they refuse, changing nothing, a vehicle whose speed
    is a float32 (highway-env's own update would round it otherwise), and `_step_all` a road
    with history."""
    from replication.fast import highway as fast

    taken, original = [], fast._step_all
    monkeypatch.setattr(fast, "_step_all", lambda road, dt: taken.append(original(road, dt))
                        or taken[-1])
    acted, act_all = [], fast._act_all
    monkeypatch.setattr(fast, "_act_all", lambda road: acted.append(act_all(road)) or acted[-1])
    assert _same_trajectories("highway-fast-v0", 2, {"duration": 4}) > 0
    assert taken and all(taken) and acted and all(acted)
    env, _ = make_highway("highway-fast-v0")
    env.reset(seed=0)
    road = env.unwrapped.road
    before = [v.position.copy() for v in road.vehicles]
    road.record_history = True
    assert original(road, 0.2) is False
    road.record_history = False
    road.vehicles[1].speed = np.float32(road.vehicles[1].speed)
    assert original(road, 0.2) is False and act_all(road) is False
    assert all(np.array_equal(a, v.position) for a, v in zip(before, road.vehicles))


def test_a_wrong_lane_from_the_array_step_is_caught_by_the_trajectory_comparison(monkeypatch):
    """The comparison with highway-env's env sees what `_step_all` gets wrong: here each
    vehicle's closest lane taken one row off."""
    from replication.fast import highway as fast

    original = fast._closest_lanes

    def off(table, position, heading):
        rows = original(table, position, heading)
        return None if rows is None else (rows + 1) % len(table[0])

    monkeypatch.setattr(fast, "_closest_lanes", off)
    with pytest.raises(AssertionError):
        _same_trajectories("highway-fast-v0", 3, {"duration": 4})


def test_a_wrong_steering_from_the_array_act_is_caught_by_the_trajectory_comparison(monkeypatch):
    """The comparison with highway-env's env sees what `_steering_all` gets wrong: here every
    steering angle's sign."""
    from replication.fast import highway as fast

    original = fast._steering_all

    def off(road, vehicles, table):
        angles = original(road, vehicles, table)
        return None if angles is None else [-a for a in angles]

    monkeypatch.setattr(fast, "_steering_all", off)
    with pytest.raises(AssertionError):
        _same_trajectories("highway-fast-v0", 3, {"duration": 4})


def _branch_lines(function, markers: dict) -> dict:
    """name -> line number in `function`'s source of the n-th line containing a text, for
    ``markers`` of name -> (text, n)."""
    import inspect

    lines, first = inspect.getsourcelines(function)
    found = {}
    for name, (text, n) in markers.items():
        hits = [first + k for k, line in enumerate(lines) if text in line]
        found[name] = hits[n]
    return found


def _lines_run(functions: list):
    """A context manager recording the (code, line) pairs run in `functions`' code objects."""
    import contextlib
    import sys

    codes = {f.__code__ for f in functions}
    seen: set = set()

    def local(frame, event, arg):
        if event == "line":
            seen.add((frame.f_code, frame.f_lineno))
        return local

    def tracer(frame, event, arg):
        return local if frame.f_code in codes else None

    @contextlib.contextmanager
    def running():
        previous = sys.gettrace()
        sys.settrace(tracer)
        try:
            yield seen
        finally:
            sys.settrace(previous)

    return running()


def _routes_slow_and_a_forbidden_lane(env) -> None:
    """Edits a fresh scene alike in both envs so that MOBIL's rarer branches come up: every
    third IDM vehicle gets a route to a lane of the road (its route branch), every second one a
    politeness of 0.5 (highway-env's default 0 hides the followers' terms), one vehicle moves
    below 1 m/s with its lane-change timer run out, and the leftmost lane is forbidden."""
    from highway_env.vehicle.behavior import IDMVehicle

    road = env.road
    lanes = road.network.graph["0"]["1"]
    lanes[0].forbidden = True
    others = [v for v in road.vehicles if isinstance(v, IDMVehicle)]
    for k, v in enumerate(others[::3]):
        v.route = [("0", "1", k % len(lanes))]
    for v in others[1::2]:
        v.POLITENESS = 0.5
    others[1].speed, others[1].timer = 0.5, 2.0


def test_every_branch_of_mobil_and_the_lane_change_policy_is_taken_in_identical_episodes():
    """highway-env's own ``change_lane_policy`` and ``mobil``, traced in its env while ours runs
    beside it on the same actions: every branch is taken (an abort, a side lane not reachable,
    a vehicle too slow, a route in the wrong direction and one that brakes too hard, braking
    imposed on the new follower, too small a gain, a lane change accepted, a timer not run
    out), and every observation, reward and flag is the same, MOBIL at once in ours."""
    from highway_env.vehicle.behavior import IDMVehicle

    policy = _branch_lines(IDMVehicle.change_lane_policy, {
        "abort": ("self.target_lane_index = self.lane_index", 0), "not due": ("return", 1),
        "not reachable": ("continue", 0), "too slow": ("continue", 1),
        "accepted": ("self.target_lane_index = lane_index", 0)})
    mobil = _branch_lines(IDMVehicle.mobil, {
        "new follower brakes": ("return False", 0), "wrong direction": ("return False", 1),
        "route brakes": ("return False", 2), "no gain": ("return False", 3),
        "all clear": ("return True", 0)})
    with _lines_run([IDMVehicle.change_lane_policy, IDMVehicle.mobil]) as seen:
        steps = _same_trajectories("highway-fast-v0", 6, {"duration": 8},
                                   prepare=_routes_slow_and_a_forbidden_lane)
    lines = {line for _, line in seen}
    missing = [name for name, line in {**policy, **mobil}.items() if line not in lines]
    assert steps > 0 and not missing, missing


def test_crashes_and_off_road_ends_are_identical_to_highway_envs_own():
    """Episodes that end in a crash and episodes that end off the road (``offroad_terminal``,
    a steering ego) both come up, every step the same as highway-env's."""
    ends: list = []
    config = {"duration": 20, "offroad_terminal": True,
              "action": {"type": "ContinuousAction", "longitudinal": True, "lateral": True}}
    actions = np.random.default_rng(3).uniform(-1, 1, size=(10**4, 2))
    _same_trajectories("highway-fast-v0", 8, config, all_fast=False, actions=actions, ends=ends)
    _same_trajectories("highway-fast-v0", 8, {"duration": 20}, ends=ends)
    assert any(crashed for crashed, _ in ends), ends
    assert any(not on_road and not crashed for crashed, on_road in ends), ends


def _abort_scene(env) -> list:
    """Four vehicles on three lanes, all at 25 m/s: the ego far ahead; then j (lane 0) and, 30 m
    behind it, i (lane 2), both changing into lane 1; k (lane 2), 30 m ahead of j, changing
    into lane 1 too. j sees k within its desired gap and aborts; i sees j within its gap but k
    beyond it. Returns [ego, j, i, k] (road order)."""
    road = env.road
    lanes = road.network.graph["0"]["1"]
    ego, j, i, k = road.vehicles[:4]
    del road.vehicles[4:]
    for v, lane, x in ((ego, 1, 400.0), (j, 0, 130.0), (i, 2, 100.0), (k, 2, 160.0)):
        v.lane_index = ("0", "1", lane)
        v.lane = lanes[lane]
        v.position = lanes[lane].position(x, 0.0)
        v.heading, v.speed = lanes[lane].heading_at(x), 25.0
        v.target_lane_index = ("0", "1", 1) if v is not ego else v.lane_index
    return [ego, j, i, k]


def test_an_abort_reads_the_targets_the_vehicles_before_it_have_just_decided(monkeypatch):
    """The one order-dependent check of ``Road.act``: j, acting before i, aborts its change into
    lane 1, so i, which would abort for j's old target, goes on. Ours replays the aborts in
    vehicle order and keeps highway-env's decisions; reading every target as it stood before
    the act (what deciding all at once would read) makes i abort, and is caught."""
    from replication.fast import highway as fast

    def decisions(env):
        road = env.road
        _abort_scene(env)
        road.act()
        return [(v.target_lane_index, v.action["acceleration"]) for v in road.vehicles]

    theirs = gym.make("highway-fast-v0", config={"lanes_count": 3})
    ours, _ = make_highway("highway-fast-v0", {"lanes_count": 3})
    theirs.reset(seed=0)
    ours.reset(seed=0)
    expected = decisions(theirs.unwrapped)
    assert [t[2] for t, _ in expected[1:]] == [0, 1, 1]  # j aborted; i and k go on
    assert decisions(ours.unwrapped) == expected

    start = {}
    lane_decisions, aborts = fast._lane_decisions, fast._aborts

    def at_once(road, acting, scene):
        start["targets"] = [v.target_lane_index for v in road.vehicles]
        lane_decisions(road, acting, scene)

    monkeypatch.setattr(fast, "_lane_decisions", at_once)
    monkeypatch.setattr(fast, "_aborts", lambda v, vs, seen: aborts(v, vs, start["targets"]))
    ours.reset(seed=0)
    wrong = decisions(ours.unwrapped)
    assert wrong != expected and wrong[2][0][2] == 2  # i aborted too


def test_close_objects_are_highway_envs_for_every_option_of_the_query():
    """`IndexedRoad.close_objects_to` (the observation's query, in arrays) returns the objects
    and order of highway-env's ``Road.close_objects_to`` for every vehicle as observer, behind or
    not, sorted or not, with and without a count."""
    from highway_env.road.road import Road

    env, _ = make_highway("highway-fast-v0", {"duration": 6})
    compared = 0
    for seed in range(3):
        env.reset(seed=seed)
        for step in range(6):
            road = env.unwrapped.road
            for vehicle in road.vehicles[::4]:
                for options in ({}, {"see_behind": False}, {"sort": False}, {"count": 4},
                                {"see_behind": False, "count": 3, "vehicles_only": True}):
                    ours = road.close_objects_to(vehicle, 80.0, **options)
                    theirs = Road.close_objects_to(road, vehicle, 80.0, **options)
                    assert [id(v) for v in ours] == [id(v) for v in theirs], (seed, step, options)
                    compared += bool(theirs)
            if env.step(int(step % 5))[2]:
                break
    assert compared > 50
