"""The exact rewrites of highway-env 1.12.1's simulation step: the same floats, in fewer
Python calls. The seam `speed_up` is what `replication.envs.highway` calls: it swaps the
classes of an env's road, network, observation and vehicles for the rewrites here, in place
(the same objects, state and generators), when `replication.fast.proven` says the installed
highway-env is the proven one; otherwise it leaves highway-env's own code running.

The rewrites: lanes that remember their local coordinates (`MemoStraightLane`), a network that
finds a position's closest lane from a table (`FastRoadNetwork`), a road that finds neighbours
and collision candidates from arrays, and acts and steps every vehicle at once (`IndexedRoad`;
`_act_all`: MOBIL, steering and the IDM for all vehicles in arrays from one `_Scene`, the
order-dependent aborts replayed in vehicle order; `_step_all`: the kinematics and each vehicle's
closest lane in arrays; the neighbour search, the IDM and the collision pre-check are
`replication.fast.traffic`'s numba kernels), a kinematic observation in numpy
(`FastKinematicObservation`), and highway-env's IDM and steering code with scalar clips and
cached kinematics (`FAST_VEHICLES`). `tests/test_highway_exact.py` proves them step by step
against highway-env's own env.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from highway_env import utils as highway_utils
from highway_env.envs.common.observation import KinematicObservation
from highway_env.road.lane import AbstractLane, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle as HighwayVehicle
from highway_env.vehicle.objects import Landmark

from replication.fast import traffic
from replication.fast.proven import enabled

__all__ = ["speed_up", "MemoStraightLane", "FastRoadNetwork", "IndexedRoad",
           "FastKinematicObservation", "FAST_VEHICLES"]


class _LaneTable:
    """Every candidate vehicle's coordinates in one lane, as Python lists: s, on-lane flags."""

    def __init__(self, lane: Any, candidates: list) -> None:
        self.s, self.on = [], []
        straight = type(lane) is MemoStraightLane
        if straight:  # ``AbstractLane.on_lane`` with margin 1 for a straight lane, inlined
            half, low, high = lane.width / 2 + 1, -lane.VEHICLE_LENGTH, lane.length + lane.VEHICLE_LENGTH
        for v in candidates:
            s, lateral = lane.local_coordinates(v.position)
            self.s.append(s)
            if straight:
                self.on.append(abs(lateral) <= half and low <= s < high)
            else:
                self.on.append(lane.on_lane(v.position, s, lateral, margin=1))


def _lanes_offsets(road: Any, lane: Any, lane_index: tuple) -> list:
    """The lanes ``Road.neighbour_vehicles`` searches, in its order, with offsets."""
    lanes_offsets = [(lane, 0)]
    if road.neighbour_vehicles_connected_lanes:
        _from, _to, _id = lane_index
        for next_lanes in road.network.graph.get(_to, {}).values():
            if _id < len(next_lanes):
                lanes_offsets.append((next_lanes[_id], lane.length))
            elif next_lanes:
                lanes_offsets.append((next_lanes[0], lane.length))
        for to_dict in road.network.graph.values():
            if _from in to_dict:
                prev_lanes = to_dict[_from]
                if _id < len(prev_lanes):
                    prev_lane = prev_lanes[_id]
                elif prev_lanes:
                    prev_lane = prev_lanes[0]
                else:
                    continue
                lanes_offsets.append((prev_lane, -prev_lane.length))
    return lanes_offsets


class MemoStraightLane(StraightLane):
    """highway-env's ``StraightLane`` whose ``local_coordinates`` remembers its answers by
    position (the exact float64 bytes) until `IndexedRoad` steps the vehicles. One
    simulation step asks it the same questions many times: every vehicle's closest lane
    (``Vehicle.on_state_update``, all lanes), the neighbour tables, steering and
    ``lane_distance_to`` all ask for the same vehicle positions, which only move in
    ``Road.step``. A remembered answer is the value computed for those same bytes, so
    nothing changes. A new answer is computed in Python floats (`_coordinates`) where that
    rounds as numpy does, else by ``StraightLane.local_coordinates``."""

    _memo: dict
    _frame: tuple
    """(start, direction, lateral direction) as six Python floats."""

    def local_coordinates(self, position: Any) -> tuple[float, float]:
        if (type(position) is not np.ndarray or position.dtype != np.float64
                or position.shape != (2,)):
            return super().local_coordinates(position)
        key = position.tobytes()
        found = self._memo.get(key)
        if found is None:
            if self._frame is None:
                found = super().local_coordinates(position)
            else:
                found = self._coordinates(*position.tolist())
            self._memo[key] = found
        return found

    def _coordinates(self, p0: float, p1: float) -> tuple[float, float]:
        """``StraightLane.local_coordinates`` in Python floats: ``position - start`` and the two
        2-vector ``np.dot`` products, which round as ``a0 * b0 + a1 * b1`` where `_dot_is_plain`
        (the pinned OpenBLAS kernel; ``tests/test_highway_exact.py`` checks whole trajectories)."""
        s0, s1, u0, u1, v0, v1 = self._frame
        d0, d1 = p0 - s0, p1 - s1
        return d0 * u0 + d1 * u1, d0 * v0 + d1 * v1


class FastRoadNetwork(RoadNetwork):
    """highway-env's ``RoadNetwork`` whose ``get_closest_lane_index`` (every vehicle, every
    simulation step, over every lane) computes ``AbstractLane.distance_with_heading`` inline
    and takes the first smallest distance in Python instead of ``np.argmin`` of a list (the
    same index: numpy's argmin is the first minimum too; with a NaN among the distances it
    falls back to numpy's rule, the first NaN)."""

    def get_closest_lane_index(self, position: Any, heading: float | None = None) -> tuple:
        if heading is None:
            return super().get_closest_lane_index(position, heading)
        best_index, best = None, None
        for _from, to_dict in self.graph.items():
            for _to, lanes in to_dict.items():
                for _id, lane in enumerate(lanes):
                    s, r = lane.local_coordinates(position)
                    angle = abs(lane.local_angle(heading, s))
                    d = abs(r) + max(s - lane.length, 0) + max(0 - s, 0) + 1.0 * angle
                    if d != d:
                        return super().get_closest_lane_index(position, heading)
                    if best is None or d < best:
                        best_index, best = (_from, _to, _id), d
        return best_index


@functools.lru_cache(maxsize=None)
def _dot_is_plain() -> bool:
    """Whether numpy's ``np.dot`` of two float64 2-vectors rounds as ``a0 * b0 + a1 * b1`` in
    this process (OpenBLAS's ``ddot``: so on its Haswell kernel, which
    `replication.experiment.codepaths` pins; a kernel that fuses the second product differs in
    about a quarter of random inputs, so 256 of them tell)."""
    pairs = np.random.default_rng(0).normal(size=(256, 2, 2)) * [[[300.0], [1.0]]]
    return all(float(np.dot(a, b)) == a[0] * b[0] + a[1] * b[1] for a, b in pairs)


def _plain_frame(lane: Any) -> bool:
    """Whether the lane's start and directions are 2-vectors that convert to float64 exactly
    (as numpy converts them in ``position - start``)."""
    arrays = (lane.start, lane.direction, lane.direction_lateral)
    return all(isinstance(a, np.ndarray) and a.shape == (2,)
               and (a.dtype == np.float64 or a.dtype == np.float32
                    or (a.dtype.kind in "iu" and np.all(np.abs(a) < 2**53)))
               for a in arrays)


def _memo_lanes(network: Any) -> list:
    """Every ``StraightLane`` of `network` made a `MemoStraightLane` (the same object)."""
    lanes = []
    for to_dict in network.graph.values():
        for lane_list in to_dict.values():
            for lane in lane_list:
                if type(lane) is StraightLane:
                    lane.__class__, lane._memo, lane._frame = MemoStraightLane, {}, None
                    if _dot_is_plain() and _plain_frame(lane):
                        lane._frame = tuple(float(x) for x in (
                            *lane.start, *lane.direction, *lane.direction_lateral))
                    lanes.append(lane)
    return lanes


def _collision_rules() -> tuple:
    from highway_env.vehicle.objects import RoadObject

    return RoadObject.handle_collisions, RoadObject._is_colliding


_HANDLE, _IS_COLLIDING = _collision_rules()


def _near_pairs(vehicles: list, dt: float) -> list[list[int]]:
    """For each vehicle i, the later vehicles j (ascending) for which ``handle_collisions(i, j)``
    might have an effect. It has none unless one of the two checks collisions and both are
    collidable, or when ``RoadObject._is_colliding``'s spherical pre-check
    ``|p_j - p_i| > (d_i + d_j) / 2 + v_i dt`` holds. Here the distances are computed for all
    pairs at once, in plain float64 (numpy's ``norm`` of one pair rounds differently, by an ulp
    or two), and a pair is dropped only when it is farther than the bound by a relative margin
    of 1e-9, so every pair the exact check could keep is kept (and checked by highway-env's own
    code), instead of highway-env's O(n^2) Python loop of pre-checks."""
    n = len(vehicles)
    if not all(type(v).handle_collisions is _HANDLE and type(v)._is_colliding is _IS_COLLIDING
               for v in vehicles):  # a vehicle class with its own collision rule: check all
        return [list(range(i + 1, n)) for i in range(n)]
    checks = np.array([bool(v.check_collisions) for v in vehicles])
    collidable = np.array([bool(v.collidable) for v in vehicles])
    if not checks.any() or not collidable.any():  # every pair returns at its first test
        return [[] for _ in range(n)]
    position = np.array([v.position for v in vehicles], dtype=np.float64)
    diagonal = np.array([v.diagonal for v in vehicles], dtype=np.float64)
    speed = np.array([v.speed for v in vehicles], dtype=np.float64)
    # handle_collisions returns at once unless one of the two checks collisions and both are
    # collidable
    tested = (checks[:, None] | checks[None, :]) & collidable[:, None] & collidable[None, :]
    near: list[list[int]] = [[] for _ in range(n)]
    for i, j in traffic.near_pairs(position, diagonal, speed, dt, tested).tolist():
        near[i].append(j)
    return near


def _lane_table(road: Any) -> tuple | None:
    """The network's lanes as arrays for `_closest_lanes` (their indices and objects, starts,
    directions, lengths and headings), or None unless every lane is a `MemoStraightLane` whose
    coordinates are plain float sums (``_frame``); kept on the road, keyed by the lanes."""
    if type(road.network) is not FastRoadNetwork:
        return None
    lanes = [((_from, _to, _id), lane) for _from, to_dict in road.network.graph.items()
             for _to, lane_list in to_dict.items() for _id, lane in enumerate(lane_list)]
    key = tuple(id(lane) for _, lane in lanes)
    cached = getattr(road, "_lane_arrays", None)
    if cached is not None and cached[0] == key:
        return cached[1]
    table = None
    if lanes and all(type(lane) is MemoStraightLane and lane._frame is not None
                     for _, lane in lanes):
        frames = np.array([lane._frame for _, lane in lanes], dtype=np.float64)
        table = ([i for i, _ in lanes], [lane for _, lane in lanes], frames,
                 np.array([float(lane.length) for _, lane in lanes]),
                 np.array([lane.heading for _, lane in lanes], dtype=np.float64))
    road._lane_arrays = (key, table)
    return table


def _closest_lanes(table: tuple, position: np.ndarray, heading: np.ndarray) -> np.ndarray | None:
    """`FastRoadNetwork.get_closest_lane_index` of every vehicle at once (`traffic.closest_lanes`:
    `MemoStraightLane._coordinates`' plain sums, the same roundings); None where a distance is
    NaN (highway-env's own rule then decides)."""
    _, _, frames, length, lane_heading = table
    rows, numbers = traffic.closest_lanes(frames, length, lane_heading, position, heading)
    return rows if numbers else None


def _all_plain(vehicles: list) -> bool:
    """Whether every vehicle is one of `FAST_VEHICLES` with a float64 2-vector position and a
    speed and heading of `_SCALARS` (a float32 or another type would round otherwise in
    highway-env's own code): what `_step_all` and `_act_all` compute in arrays."""
    for v in vehicles:
        p = v.position
        if not (type(v) in _FAST_TYPES and type(p) is np.ndarray
                and (p.dtype is _FLOAT64 or p.dtype == np.float64) and p.shape == (2,)
                and type(v.speed) in _SCALARS and type(v.heading) in _SCALARS):
            return False
    return True


_FLOAT64 = np.dtype(np.float64)
"""numpy's float64 dtype object, which new float64 arrays share: an identity test first, the
comparison only for others (an unpickled array's)."""


def _step_all(road: Any, dt: float) -> bool:
    """Every vehicle's ``step(dt)`` at once, where all are `FAST_VEHICLES` on a network of
    plain straight lanes without history: highway-env's ``Vehicle.step`` (after the IDM's
    ``timer += dt``) in arrays, the same elementwise float64 operations in its order, its
    ``clip_actions`` and impacts per vehicle, then each vehicle's closest lane
    (`_closest_lanes`). False, having done nothing, where that does not apply."""
    vehicles = road.vehicles
    table = _lane_table(road) if vehicles and not road.record_history else None
    if table is None or not _all_plain(vehicles):
        return False
    for v in vehicles:
        v.clip_actions()
    steering = np.array([v.action["steering"] for v in vehicles], dtype=np.float64)
    acceleration = np.array([v.action["acceleration"] for v in vehicles], dtype=np.float64)
    speed = np.array([v.speed for v in vehicles], dtype=np.float64)
    heading = np.array([v.heading for v in vehicles], dtype=np.float64)
    half = np.array([v.LENGTH / 2 for v in vehicles], dtype=np.float64)
    beta = np.arctan(1 / 2 * np.tan(steering))
    angle = heading + beta
    moved = np.stack([speed * np.cos(angle), speed * np.sin(angle)], axis=1) * dt
    heading = heading + speed * np.sin(beta) / half * dt
    new_speed = speed + acceleration * dt
    position = np.empty((len(vehicles), 2))
    for i, v in enumerate(vehicles):
        if type(v) is _FAST_IDM:
            v.timer += dt
        v.position += moved[i]
        if v.impact is not None:
            v.position += v.impact
            v.crashed = True
            v.impact = None
        v.heading = heading[i]
        v.speed = new_speed[i] if type(v.speed) is np.float64 else float(new_speed[i])
        position[i] = v.position
    rows = _closest_lanes(table, position, heading)
    if rows is None:
        for v in vehicles:
            v.on_state_update()
        return True
    indices, lanes = table[0], table[1]
    for v, row in zip(vehicles, rows.tolist()):
        v.lane_index, v.lane = indices[row], lanes[row]
    return True


def _rows_of(road: Any, table: tuple) -> dict:
    """Lane index -> row of `table`, kept on the road while the table is the same."""
    rows_of = getattr(road, "_rows_of", None)
    if rows_of is None or rows_of[0] is not table:
        rows_of = road._rows_of = (table, {index: r for r, index in enumerate(table[0])})
    return rows_of[1]


def _steering_all(road: Any, vehicles: list, table: tuple) -> list | None:
    """`_steering_control` of each of `vehicles` toward its target lane, all at once
    (`traffic.steering`: the same float64 operations in its order); None where a target lane is
    not one of the table's."""
    if not vehicles:
        return []
    rows_of = _rows_of(road, table)
    try:
        rows = np.array([rows_of[v.target_lane_index] for v in vehicles], dtype=np.int64)
    except (KeyError, TypeError):
        return None
    frames, lane_heading = table[2][rows], table[4][rows]
    position = np.array([v.position for v in vehicles], dtype=np.float64)
    speed = np.array([v.speed for v in vehicles], dtype=np.float64)
    heading = np.array([v.heading for v in vehicles], dtype=np.float64)
    constants = np.array([(v.KP_LATERAL, v.KP_HEADING, v.LENGTH, v.MAX_STEERING_ANGLE)
                          for v in vehicles], dtype=np.float64)
    return traffic.steering(frames, lane_heading, position, speed, heading, constants).tolist()


class _Scene:
    """Every vehicle's state and coordinates in every lane of `table` as arrays, for one
    ``Road.act`` (which moves nothing: positions, speeds, headings and lanes stay; only targets
    and actions change), with `MemoStraightLane._coordinates`' plain sums elementwise.
    ``ok`` is False where a vehicle's lane is not one of the table's."""

    def __init__(self, road: Any, table: tuple) -> None:
        vehicles, lanes, frames, length = road.vehicles, table[1], table[2], table[3]
        self.rows_of = _rows_of(road, table)
        self.index = {id(v): i for i, v in enumerate(vehicles)}
        rows = [self.rows_of.get(v.lane_index, -1) for v in vehicles]
        self.ok = all(r >= 0 and lanes[r] is v.lane for r, v in zip(rows, vehicles))
        self.lane_row = np.array(rows, dtype=np.int64)
        position = np.array([v.position for v in vehicles], dtype=np.float64)
        self.speed = np.array([v.speed for v in vehicles], dtype=np.float64)
        heading = np.array([v.heading for v in vehicles], dtype=np.float64)
        self.direction = np.stack([np.cos(heading), np.sin(heading)], axis=1)
        self.velocity = self.speed[:, None] * self.direction
        width = np.array([lane.width for lane in lanes], dtype=np.float64)
        margin = np.array([lane.VEHICLE_LENGTH for lane in lanes], dtype=np.float64)
        forbidden = np.array([bool(lane.forbidden) for lane in lanes])
        self.s, self.on, self.reachable = traffic.lane_scene(frames, position, width, margin,
                                                             length, forbidden)
        self.wanted = np.array([_wanted_speed(v) for v in vehicles], dtype=np.float64)
        self.end = length - margin / 2
        """Per lane row, the ``s`` past which ``AbstractLane.after_end`` is true
        (``length - VEHICLE_LENGTH / 2``)."""

    def past_end(self, vehicles: list) -> list:
        """For each of `vehicles`, whether its target lane's ``after_end`` may hold: True where
        its ``s`` there is past the end or the target lane is not one of the table's."""
        rows = np.array([self.rows_of.get(v.target_lane_index, -1) for v in vehicles],
                        dtype=np.int64)
        index = np.array([self.index[id(v)] for v in vehicles], dtype=np.int64)
        return ((rows < 0) | (self.s[rows, index] > self.end[rows])).tolist()

    def neighbours(self, ego: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``Road.neighbour_vehicles`` of each vehicle ``ego[q]`` in lane row ``rows[q]`` (a
        road without objects or connected-lane search): among the other vehicles on the lane,
        the front one is the nearest at or ahead of the ego's ``s`` (the last of equals), the
        rear one the nearest behind (the first of equals); indices, -1 for none."""
        return traffic.neighbours(self.s, self.on, ego, rows)

    def accelerations(self, constants: np.ndarray, ego: np.ndarray,
                      front: np.ndarray) -> np.ndarray:
        """``IDMVehicle.acceleration(ego_vehicle, front_vehicle)`` of the vehicle whose
        (COMFORT_ACC_MAX, COMFORT_ACC_MIN, DELTA, DISTANCE_WANTED, TIME_WANTED) are
        ``constants[q]``, for each query (`traffic.accelerations`: the projected dot a plain
        sum, `_dot_is_plain`); 0 where ``ego[q]`` is -1 (none), no gap term where ``front[q]``
        is -1."""
        return traffic.accelerations(self.speed, self.wanted, self.s, self.lane_row,
                                     self.velocity, self.direction, constants, ego, front)


def _wanted_speed(v: Any) -> float:
    """The target speed ``IDMVehicle.acceleration`` reads of `v`, clipped by its lane's limit."""
    wanted = getattr(v, "target_speed", 0)
    if v.lane and v.lane.speed_limit is not None:
        wanted = _clip(wanted, 0, v.lane.speed_limit)
    return wanted


def _constants(vehicles: list) -> np.ndarray:
    """The IDM constants `_Scene.accelerations` takes, a row per vehicle."""
    return np.array([(v.COMFORT_ACC_MAX, v.COMFORT_ACC_MIN, v.DELTA, v.DISTANCE_WANTED,
                      v.TIME_WANTED) for v in vehicles], dtype=np.float64)


def _idm_accelerations(scene: _Scene, idm: list) -> list:
    """The acceleration each of the IDM vehicles `idm` stores in its ``act``: the IDM toward the
    front vehicle of its lane and, mid lane change, of its target lane, the smaller, clipped by
    ``ACC_MAX`` (`_idm_finish`'s arithmetic, all at once)."""
    if not idm:
        return []
    ego = np.array([scene.index[id(v)] for v in idm], dtype=np.int64)
    changing = np.array([k for k, v in enumerate(idm) if v.lane_index != v.target_lane_index],
                        dtype=np.int64)
    target = np.array([scene.rows_of[idm[k].target_lane_index] for k in changing.tolist()],
                      dtype=np.int64)
    queries = np.concatenate([ego, ego[changing]])
    front, _ = scene.neighbours(queries, np.concatenate([scene.lane_row[ego], target]))
    constants = _constants(idm)
    acc = scene.accelerations(constants[np.concatenate([np.arange(len(idm)), changing])],
                              queries, front)
    own, mid = acc[:len(idm)], acc[len(idm):]
    own[changing] = np.where(mid < own[changing], mid, own[changing])
    limit = np.array([v.ACC_MAX for v in idm], dtype=np.float64)
    return np.where(own < -limit, -limit, np.where(own > limit, limit, own)).tolist()


def _mobil_all(scene: _Scene, due: list) -> None:
    """``change_lane_policy``'s decision of each vehicle of `due` (IDM vehicles on their target
    lane, without a route, whose timer has run out: the timer is reset) at once: each side lane
    in ``side_lanes``' order that is reachable while the vehicle moves (``|speed| >= 1``) and
    that ``IDMVehicle.mobil`` accepts becomes its target, the last such. MOBIL reads positions,
    speeds, lanes and target speeds, none of which ``Road.act`` changes, and no other vehicle's
    target lane: so the order of decisions is free."""
    pairs = []
    for v in due:
        v.timer = 0
        i = scene.index[id(v)]
        for lane_index in v.road.network.side_lanes(v.lane_index):
            row = scene.rows_of[lane_index]
            if scene.reachable[row, i] and not np.abs(v.speed) < 1:
                pairs.append((v, i, row, lane_index))
    if not pairs:
        return
    ego = np.array([i for _, i, _, _ in pairs], dtype=np.int64)
    new_front, new_rear = scene.neighbours(ego, np.array([r for _, _, r, _ in pairs]))
    old_front, old_rear = scene.neighbours(ego, scene.lane_row[ego])
    constants = _constants([v for v, _, _, _ in pairs])
    a = scene.accelerations(np.tile(constants, (6, 1)),
                            np.concatenate([new_rear, new_rear, ego, ego, old_rear, old_rear]),
                            np.concatenate([new_front, ego, new_front, old_front, ego, old_front]))
    new_a, new_pred_a, self_pred_a, self_a, old_a, old_pred_a = a.reshape(6, len(pairs))
    braking = np.array([v.LANE_CHANGE_MAX_BRAKING_IMPOSED for v, _, _, _ in pairs])
    politeness = np.array([v.POLITENESS for v, _, _, _ in pairs], dtype=np.float64)
    gain = np.array([v.LANE_CHANGE_MIN_ACC_GAIN for v, _, _, _ in pairs], dtype=np.float64)
    jerk = self_pred_a - self_a + politeness * (new_pred_a - new_a + old_pred_a - old_a)
    accept = ~(new_pred_a < -braking) & ~(jerk < gain)
    for (v, _, _, lane_index), yes in zip(pairs, accept.tolist()):
        if yes:
            v.target_lane_index = lane_index


def _aborts(vehicle: Any, vehicles: list, seen: list) -> None:
    """``change_lane_policy`` of `vehicle` mid lane change: it aborts (targets its own lane again)
    when another controlled vehicle, not on the target lane, already targets it within the
    desired gap ahead. The others' targets are `seen`: what highway-env's ``Road.act`` shows at
    this vehicle's turn (the vehicles before it have decided, those after it not yet)."""
    from highway_env.vehicle.controller import ControlledVehicle

    target = vehicle.target_lane_index
    if vehicle.lane_index[:2] != target[:2]:
        return
    for v, v_target in zip(vehicles, seen):
        if (v is not vehicle and v.lane_index != target and isinstance(v, ControlledVehicle)
                and v_target == target):
            d = vehicle.lane_distance_to(v)
            if 0 < d < vehicle.desired_gap(vehicle, v):
                vehicle.target_lane_index = vehicle.lane_index
                break


def _lane_decisions(road: Any, acting: list, scene: _Scene) -> None:
    """Every acting vehicle's ``follow_road`` (in vehicle order: it may draw from the road's
    generator; it does nothing unless its target lane ends behind it, `_Scene.past_end`), then
    MOBIL for all vehicles due at once (`_mobil_all`; a vehicle with a route runs highway-env's
    own policy), then the aborts in vehicle order (`_aborts`), each reading the targets as
    highway-env's sequential ``Road.act`` would show them."""
    vehicles = road.vehicles
    seen = [v.target_lane_index for v in vehicles]
    for v, past in zip(acting, scene.past_end(acting)):
        if past:
            v.follow_road()
    lane_changing = [v for v in acting if type(v) is _FAST_IDM and v.enable_lane_change]
    deciding = {id(v) for v in lane_changing if v.lane_index != v.target_lane_index}
    due = [v for v in lane_changing if id(v) not in deciding
           and highway_utils.do_every(v.LANE_CHANGE_DELAY, v.timer)]
    for v in due:
        if v.route:
            v.change_lane_policy()
    _mobil_all(scene, [v for v in due if not v.route])
    for i, v in enumerate(vehicles):
        if id(v) in deciding:
            _aborts(v, vehicles, seen)
        seen[i] = v.target_lane_index


def _act_all(road: Any) -> bool:
    """``Road.act`` for all vehicles at once where all are `FAST_VEHICLES` on plain straight
    lanes: first the lane decisions (`_lane_decisions`: MOBIL at once, the order-dependent parts
    in vehicle order), then the steering of all (`_steering_all`), then the IDM accelerations of
    all (`_idm_accelerations`), then each vehicle's stored action in vehicle order. A vehicle's
    act reads no other vehicle's action or speed command, its steering and acceleration only
    targets decided before, so what it computes is highway-env's. Where a road object,
    connected-lane search or a lane outside the table stands in the way, the lane decisions and
    accelerations run per vehicle (highway-env's order). False, having done nothing, where
    nothing applies."""
    vehicles = road.vehicles
    table = _lane_table(road) if vehicles else None
    if table is None or not _all_plain(vehicles):
        return False
    acting = [v for v in vehicles if not (type(v) is _FAST_IDM and v.crashed)]
    scene = None if road.objects or road.neighbour_vehicles_connected_lanes else _Scene(road, table)
    if scene is not None and not scene.ok:
        scene = None
    if scene is not None:
        _lane_decisions(road, acting, scene)
    else:
        for v in acting:
            v.follow_road()
            if type(v) is _FAST_IDM and v.enable_lane_change:
                v.change_lane_policy()
    steering = _steering_all(road, acting, table)
    if steering is None:
        steering = [v.steering_control(v.target_lane_index) for v in acting]
    idm = [v for v in acting if type(v) is _FAST_IDM]
    accelerations = {}
    if scene is not None and all(v.target_lane_index in scene.rows_of for v in idm):
        accelerations = dict(zip(map(id, idm), _idm_accelerations(scene, idm)))
    for v, angle in zip(acting, steering):
        if id(v) in accelerations:
            HighwayVehicle.act(v, {"steering": _clip(angle, -v.MAX_STEERING_ANGLE,
                                                     v.MAX_STEERING_ANGLE),
                                   "acceleration": accelerations[id(v)]})
        elif type(v) is _FAST_IDM:
            _idm_finish(v, angle)
        else:  # ControlledVehicle.act without a meta-action
            action = {"steering": angle, "acceleration": v.speed_control(v.target_speed)}
            action["steering"] = np.clip(action["steering"], -v.MAX_STEERING_ANGLE,
                                         v.MAX_STEERING_ANGLE)
            HighwayVehicle.act(v, action)
    return True


class IndexedRoad(Road):
    """highway-env's ``Road`` whose ``neighbour_vehicles`` reads per-lane tables of every
    vehicle's lane coordinates, computed once per lane and simulation step instead of once per
    query (highway-env scans all vehicles for every query, its issue #36). Exact: the same ``local_coordinates`` and ``on_lane`` calls give the same
    floats, and the selection keeps ``Road.neighbour_vehicles``'s rules (the nearest vehicle
    at or ahead of s, the last of equals; the nearest behind, the first of equals; the first
    lane a vehicle is on). Tables are dropped whenever positions change (``step``) or the
    vehicles do (keyed by their counts)."""

    memo_lanes: list = []
    """The network's `MemoStraightLane` objects, whose answers `step` drops."""

    def act(self) -> None:
        """``Road.act``: every vehicle acts, all at once (`_act_all`) where that applies."""
        if not _act_all(self):
            for vehicle in self.vehicles:
                vehicle.act()

    def step(self, dt: float) -> None:
        """``Road.step``: every vehicle steps (all at once in arrays, `_step_all`, where it
        applies), then every pair and object is checked for a collision in ``Road.step``'s
        order, except the pairs `_near_pairs` proves apart."""
        if not _step_all(self, dt):
            for vehicle in self.vehicles:
                vehicle.step(dt)
        near = _near_pairs(self.vehicles, dt)
        for i, vehicle in enumerate(self.vehicles):
            for j in near[i]:
                vehicle.handle_collisions(self.vehicles[j], dt)
            for other in self.objects:
                vehicle.handle_collisions(other, dt)
        for lane in self.memo_lanes:  # positions moved: old answers only take memory
            lane._memo.clear()
        self._tables = {}

    def _candidates(self) -> tuple[list, dict]:
        key = (len(self.vehicles), len(self.objects))
        cache = getattr(self, "_tables", None)
        if cache is None or cache.get("key") != key:
            candidates = [v for v in self.vehicles + self.objects if not isinstance(v, Landmark)]
            cache = self._tables = {"key": key, "candidates": candidates}
        return cache["candidates"], cache

    def close_objects_to(self, vehicle: Any, distance: float, count: int | None = None,
                         see_behind: bool = True, sort: bool = True,
                         vehicles_only: bool = False) -> list:
        """``Road.close_objects_to`` (the observation's query) with the distances and lane
        offsets of all vehicles in arrays, where no road object takes part and the vehicle's
        lane computes plain sums (`MemoStraightLane._frame`): ``np.linalg.norm`` of a 2-vector
        is the root of its plain dot (`_dot_is_plain`), ``lane_distance_to`` the difference of
        two ``_coordinates``; the order is the same stable sort by the absolute offset. Else,
        or with a NaN offset among those sorted, highway-env's own code."""
        lane = vehicle.lane
        if ((self.objects and not vehicles_only) or type(lane) is not MemoStraightLane
                or lane._frame is None or not _all_plain(self.vehicles)
                or not _all_plain([vehicle])):
            return super().close_objects_to(vehicle, distance, count, see_behind, sort,
                                            vehicles_only)
        s0, s1, u0, u1, _, _ = lane._frame
        position = np.array([v.position for v in self.vehicles], dtype=np.float64)
        d = position - vehicle.position
        near = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) < distance
        offset = (position[:, 0] - s0) * u0 + (position[:, 1] - s1) * u1
        own = lane._coordinates(*vehicle.position.tolist())[0]
        offset = offset - own
        if not see_behind:
            near &= -2 * vehicle.LENGTH < offset
        keep = [i for i in np.flatnonzero(near).tolist() if self.vehicles[i] is not vehicle]
        if sort:
            key = np.abs(offset[keep])
            if np.isnan(key).any():
                return super().close_objects_to(vehicle, distance, count, see_behind, sort,
                                                vehicles_only)
            keep = [keep[k] for k in np.argsort(key, kind="stable").tolist()]
        objects_ = [self.vehicles[i] for i in keep]
        return objects_[:count] if count else objects_

    def neighbour_vehicles(self, vehicle: Any, lane_index: Any = None) -> tuple:
        lane_index = lane_index or vehicle.lane_index
        if not lane_index:
            return None, None
        lane = self.network.get_lane(lane_index)
        s = lane.local_coordinates(vehicle.position)[0]
        candidates, cache = self._candidates()
        tables = []
        for search_lane, offset in _lanes_offsets(self, lane, lane_index):
            table = cache.get(id(search_lane))
            if table is None:
                table = cache[id(search_lane)] = _LaneTable(search_lane, candidates)
            tables.append((table, offset))
        s_front = s_rear = v_front = v_rear = None
        for j, v in enumerate(candidates):  # Road.neighbour_vehicles's loop, on the tables
            if v is vehicle:
                continue
            for table, offset in tables:
                if not table.on[j]:
                    continue
                s_v = table.s[j] + offset
                if s <= s_v and (s_front is None or s_v <= s_front):
                    s_front, v_front = s_v, v
                if s_v < s and (s_rear is None or s_v > s_rear):
                    s_rear, v_rear = s_v, v
                break
        return v_front, v_rear


class FastKinematicObservation(KinematicObservation):
    """highway-env's ``KinematicObservation`` built in numpy instead of pandas (whose DataFrame
    construction and normalization dominate highway-env's observation), for the
    features that need no lane geometry (`SIMPLE`; others fall back to highway-env's own
    code). Exact: the same values (``position``, ``velocity``, the ego's subtracted as in
    ``Vehicle.to_dict``), the same ``lmap`` and clipping arithmetic in float64, the same rows,
    padding, order and cast."""

    SIMPLE = ("presence", "x", "y", "vx", "vy")

    def _row(self, vehicle: Any, origin: Any) -> list[float]:
        velocity = vehicle.velocity
        d = {"presence": 1, "x": vehicle.position[0], "y": vehicle.position[1],
             "vx": velocity[0], "vy": velocity[1]}
        if origin is not None:
            o_velocity = origin.velocity
            for key, value in (("x", origin.position[0]), ("y", origin.position[1]),
                               ("vx", o_velocity[0]), ("vy", o_velocity[1])):
                d[key] -= value
        return [d[f] for f in self.features]

    def _ranges(self) -> dict:
        if not self.features_range:  # as KinematicObservation.normalize_obs sets them
            side_lanes = self.env.road.network.all_side_lanes(self.observer_vehicle.lane_index)
            self.features_range = {
                "x": [-5.0 * HighwayVehicle.MAX_SPEED, 5.0 * HighwayVehicle.MAX_SPEED],
                "y": [-AbstractLane.DEFAULT_WIDTH * len(side_lanes),
                      AbstractLane.DEFAULT_WIDTH * len(side_lanes)],
                "vx": [-2 * HighwayVehicle.MAX_SPEED, 2 * HighwayVehicle.MAX_SPEED],
                "vy": [-2 * HighwayVehicle.MAX_SPEED, 2 * HighwayVehicle.MAX_SPEED],
            }
        return self.features_range

    def observe(self) -> np.ndarray:
        if not self.env.road or set(self.features) - set(self.SIMPLE):
            return super().observe()
        from highway_env import utils

        ego = self.observer_vehicle
        close = self.env.road.close_objects_to(
            ego, self.env.PERCEPTION_DISTANCE, count=self.vehicles_count - 1,
            see_behind=self.see_behind, sort=self.order == "sorted",
            vehicles_only=not self.include_obstacles)
        origin = ego if not self.absolute else None
        rows = [self._row(ego, None)]
        if close:
            rows += [self._row(v, origin) for v in close[-self.vehicles_count + 1:]]
        data = np.array(rows, dtype=np.float64)
        if self.normalize:
            for feature, f_range in self._ranges().items():
                if feature in self.features:
                    j = self.features.index(feature)
                    data[:, j] = utils.lmap(data[:, j], [f_range[0], f_range[1]], [-1, 1])
                    if self.clip:
                        data[:, j] = np.clip(data[:, j], -1, 1)
        if len(data) < self.vehicles_count:
            data = np.concatenate([data, np.zeros((self.vehicles_count - len(data),
                                                   len(self.features)))])
        obs = data.copy()
        if self.order == "shuffled":
            self.env.np_random.shuffle(obs[1:])
        return obs.astype(self.space().dtype)


def _clip(x: Any, low: float, high: float) -> Any:
    """``np.clip`` of one scalar (``low <= high``), without its array machinery: the same value,
    NaN included (every comparison with NaN is false, and ``np.clip`` returns the NaN too)."""
    return float(low) if x < low else float(high) if x > high else x


def _steering_control(self, target_lane_index: Any) -> float:
    """``ControlledVehicle.steering_control`` with scalar clips."""
    utils = highway_utils
    target_lane = self.road.network.get_lane(target_lane_index)
    lane_coords = target_lane.local_coordinates(self.position)
    lane_next_coords = lane_coords[0] + self.speed * self.TAU_PURSUIT
    lane_future_heading = target_lane.heading_at(lane_next_coords)
    lateral_speed_command = -self.KP_LATERAL * lane_coords[1]
    heading_command = np.arcsin(_clip(lateral_speed_command / utils.not_zero(self.speed), -1, 1))
    heading_ref = lane_future_heading + _clip(heading_command, -np.pi / 4, np.pi / 4)
    heading_rate_command = self.KP_HEADING * utils.wrap_to_pi(heading_ref - self.heading)
    slip_angle = np.arcsin(_clip(
        self.LENGTH / 2 / utils.not_zero(self.speed) * heading_rate_command, -1, 1))
    steering_angle = np.arctan(2 * np.tan(slip_angle))
    steering_angle = _clip(steering_angle, -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)
    return float(steering_angle)


def _idm_act(self, action: Any = None) -> None:
    """``IDMVehicle.act`` with scalar clips."""
    if self.crashed:
        return
    self.follow_road()
    if self.enable_lane_change:
        self.change_lane_policy()
    _idm_finish(self, self.steering_control(self.target_lane_index))


def _idm_finish(self, steering: float) -> None:
    """The rest of ``IDMVehicle.act`` once the lane decisions are made and `steering` computed:
    the IDM acceleration in the current (and target) lane, clipped, and the stored action."""
    action = {}
    action["steering"] = _clip(steering, -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)
    front_vehicle, rear_vehicle = self.road.neighbour_vehicles(self, self.lane_index)
    action["acceleration"] = self.acceleration(
        ego_vehicle=self, front_vehicle=front_vehicle, rear_vehicle=rear_vehicle)
    if self.lane_index != self.target_lane_index:
        front_vehicle, rear_vehicle = self.road.neighbour_vehicles(self, self.target_lane_index)
        target_idm_acceleration = self.acceleration(
            ego_vehicle=self, front_vehicle=front_vehicle, rear_vehicle=rear_vehicle)
        action["acceleration"] = min(action["acceleration"], target_idm_acceleration)
    action["acceleration"] = _clip(action["acceleration"], -self.ACC_MAX, self.ACC_MAX)
    HighwayVehicle.act(self, action)


def _idm_acceleration(self, ego_vehicle: Any, front_vehicle: Any = None,
                      rear_vehicle: Any = None) -> float:
    """``IDMVehicle.acceleration`` with a scalar clip."""
    utils = highway_utils
    if not ego_vehicle or not isinstance(ego_vehicle, HighwayVehicle):
        return 0
    ego_target_speed = _wanted_speed(ego_vehicle)
    acceleration = self.COMFORT_ACC_MAX * (1 - np.power(
        max(ego_vehicle.speed, 0) / abs(utils.not_zero(ego_target_speed)), self.DELTA))
    if front_vehicle:
        d = ego_vehicle.lane_distance_to(front_vehicle)
        acceleration -= self.COMFORT_ACC_MAX * np.power(
            self.desired_gap(ego_vehicle, front_vehicle) / utils.not_zero(d), 2)
    return acceleration


_ROOT_OF: dict = {}
"""``np.sqrt(ab)`` of the IDM gap by ``ab`` (a constant of the class)."""


def _idm_desired_gap(self, ego_vehicle: Any, front_vehicle: Any = None,
                     projected: bool = True) -> float:
    """``IDMVehicle.desired_gap`` with its constant square root remembered."""
    d0 = self.DISTANCE_WANTED
    tau = self.TIME_WANTED
    ab = -self.COMFORT_ACC_MAX * self.COMFORT_ACC_MIN
    dv = (np.dot(ego_vehicle.velocity - front_vehicle.velocity, ego_vehicle.direction)
          if projected else ego_vehicle.speed - front_vehicle.speed)
    root = _ROOT_OF.get(ab)
    if root is None:
        root = _ROOT_OF[ab] = np.sqrt(ab)
    return d0 + ego_vehicle.speed * tau + ego_vehicle.speed * dv / (2 * root)


def _cached_direction(self) -> np.ndarray:
    heading = self.heading
    if self._direction_of is not heading:
        d = np.array([np.cos(heading), np.sin(heading)])
        d.flags.writeable = False
        self._direction_cache, self._direction_of = d, heading
    return self._direction_cache


def _cached_velocity(self) -> np.ndarray:
    speed, heading = self.speed, self.heading
    of = self._velocity_of
    if of is None or of[0] is not speed or of[1] is not heading:
        v = speed * self.direction
        v.flags.writeable = False
        self._velocity_cache, self._velocity_of = v, (speed, heading)
    return self._velocity_cache


class _CachedKinematics:
    """The class attributes of the fast vehicles' ``direction`` and ``velocity``: highway-env
    recomputes ``[cos h, sin h]`` and its product with the speed at every read (several per
    vehicle and step); these keep them while the heading and speed objects stay the same ones, as
    read-only arrays (a caller writing into one fails loudly)."""

    direction, velocity = property(_cached_direction), property(_cached_velocity)
    _direction_of = _velocity_of = None


def _fast_vehicle_classes() -> dict:
    """Subclasses of highway-env's ``IDMVehicle`` and ``MDPVehicle`` whose ``act``,
    ``acceleration``, ``desired_gap`` and ``steering_control`` are highway-env 1.12.1's own code
    (copied from ``highway_env/vehicle/behavior.py`` and ``controller.py``) with every scalar
    ``np.clip`` replaced by `_clip` (numpy's clip of a Python float is slow, and the step makes
    some ten such calls per vehicle) and the constant ``np.sqrt(ab)`` of the IDM gap remembered; their ``direction`` and
    ``velocity`` are cached while heading and speed are unchanged (`_CachedKinematics`). Nothing
    else changes (``np.arcsin``, ``np.power``, ``np.dot`` stay numpy's, so every float is the
    same: numpy's power and dot differ from Python's ``**`` and a plain sum of products in some
    inputs; `tests/test_highway_exact.py`). Keyed by the class each replaces. The attributes are
    copied into each class body, not inherited from a mixin, so that ``__class__`` can be swapped
    on highway-env's instances (a mixin base changes the layout Python checks)."""
    from highway_env.vehicle.behavior import IDMVehicle
    from highway_env.vehicle.controller import MDPVehicle

    kinematics = {name: _CachedKinematics.__dict__[name]
                  for name in ("direction", "velocity", "_direction_of", "_velocity_of")}
    fast_idm = type("FastIDMVehicle", (IDMVehicle,), {
        **kinematics, "__module__": __name__, "act": _idm_act, "acceleration": _idm_acceleration,
        "desired_gap": _idm_desired_gap, "steering_control": _steering_control})
    fast_mdp = type("FastMDPVehicle", (MDPVehicle,), {
        **kinematics, "__module__": __name__, "steering_control": _steering_control})
    return {IDMVehicle: fast_idm, MDPVehicle: fast_mdp}


FAST_VEHICLES = _fast_vehicle_classes()
_FAST_TYPES = frozenset(FAST_VEHICLES.values())
_SCALARS = (float, int, np.float64)
"""The types of speed and heading whose update `_step_all` computes as highway-env does."""
_FAST_IDM = next(c for c in _FAST_TYPES if c.__name__ == "FastIDMVehicle")



def speed_up(env: Any, part: str) -> None:
    """Swap `part` of highway-env env `env` for its rewrite, in place, where the installed
    highway-env is the proven one (`enabled`): ``"observation"`` (a kinematic observation),
    ``"road"`` (the road, its network and lanes: call after ``_create_road``) or ``"vehicles"``
    (every vehicle of a class in `FAST_VEHICLES`: call after ``_create_vehicles``)."""
    if part not in ("observation", "road", "vehicles"):
        raise ValueError(f"unknown part {part!r}: choose observation, road or vehicles")
    if not enabled("highway"):
        return
    if part == "observation":
        if type(env.observation_type) is KinematicObservation:
            env.observation_type.__class__ = FastKinematicObservation
    elif part == "road":
        road = env.road
        env.road = IndexedRoad(network=road.network, vehicles=road.vehicles,
                               road_objects=road.objects, np_random=road.np_random,
                               record_history=road.record_history,
                               neighbour_vehicles_connected_lanes=road.neighbour_vehicles_connected_lanes)
        env.road.memo_lanes = _memo_lanes(road.network)
        if type(road.network) is RoadNetwork:
            road.network.__class__ = FastRoadNetwork
    else:
        for vehicle in env.road.vehicles:
            vehicle.__class__ = FAST_VEHICLES.get(type(vehicle), type(vehicle))
