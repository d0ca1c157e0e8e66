"""Numba kernels (one thread, no fast-math) of the highway scene's per-step arithmetic over all
vehicles, for `replication.fast.highway`: lane coordinates and flags, closest lanes, steering,
neighbour search, IDM accelerations and the collision pre-check.

Each does, vehicle by vehicle, the float64 operations of the numpy expressions it replaces, in
the same order (numba without ``fastmath`` contracts nothing into fused multiply-adds), so every
value is the same; what goes is numpy's cost per call on arrays of some twenty vehicles. Their
``pow``, ``asin``, ``tan`` and ``atan`` are the C library's, which is what numpy's pinned loops
call too (`replication.experiment.codepaths`); numpy's square of ``np.power(x, 2)`` stays a
product. `tests/test_traffic.py` checks each kernel against its numpy expression,
`tests/test_highway_exact.py` whole trajectories against highway-env's own env. Pure numbers:
nothing here imports highway-env.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["lane_scene", "closest_lanes", "steering", "neighbours", "accelerations", "near_pairs"]


@numba.njit(cache=True, nogil=True)
def lane_scene(frames: np.ndarray, position: np.ndarray, width: np.ndarray, margin: np.ndarray,
               length: np.ndarray, forbidden: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every vehicle (rows of `position`) in every straight lane (rows of `frames`: start,
    direction, lateral direction): ``s``, the longitudinal coordinate (highway-env's
    ``local_coordinates`` as a plain sum of products), whether it is ``on`` the lane
    (``on_lane`` with margin 1) and whether the lane is ``reachable`` from it
    (``is_reachable_from``), lanes x vehicles."""
    lanes, count = len(frames), len(position)
    s = np.empty((lanes, count))
    on = np.empty((lanes, count), dtype=np.bool_)
    reachable = np.empty((lanes, count), dtype=np.bool_)
    for k in range(lanes):
        end = length[k] + margin[k]
        for i in range(count):
            d0, d1 = position[i, 0] - frames[k, 0], position[i, 1] - frames[k, 1]
            s_i = d0 * frames[k, 2] + d1 * frames[k, 3]
            lateral = abs(d0 * frames[k, 4] + d1 * frames[k, 5])
            s[k, i] = s_i
            on[k, i] = lateral <= width[k] / 2 + 1 and -margin[k] <= s_i and s_i < end
            reachable[k, i] = (not forbidden[k] and lateral <= 2 * width[k] and 0 <= s_i
                               and s_i < end)
    return s, on, reachable


@numba.njit(cache=True, nogil=True)
def _maximum(a: float, b: float) -> float:
    """``np.maximum`` of two floats (a NaN in `a` is kept)."""
    return a if a >= b or a != a else b


@numba.njit(cache=True, nogil=True)
def closest_lanes(frames: np.ndarray, length: np.ndarray, lane_heading: np.ndarray,
                  position: np.ndarray, heading: np.ndarray) -> tuple[np.ndarray, bool]:
    """highway-env's ``RoadNetwork.get_closest_lane_index`` of every vehicle over the straight
    lanes `frames`: per vehicle the first lane of smallest ``abs(r) + max(s - length, 0) +
    max(0 - s, 0) + 1.0 * angle`` (``distance_with_heading``, the angle wrapped to pi by the
    remainder numpy takes too). The flag is False, the rows unfinished, where a distance is
    NaN (highway-env's own rule must then decide)."""
    rows = np.zeros(len(position), dtype=np.int64)
    for i in range(len(position)):
        best = 0.0
        for k in range(len(frames)):
            d0, d1 = position[i, 0] - frames[k, 0], position[i, 1] - frames[k, 1]
            s = d0 * frames[k, 2] + d1 * frames[k, 3]
            r = d0 * frames[k, 4] + d1 * frames[k, 5]
            angle = abs(((heading[i] - lane_heading[k] + np.pi) % (2 * np.pi)) - np.pi)
            d = abs(r) + _maximum(s - length[k], 0.0) + _maximum(0 - s, 0.0) + 1.0 * angle
            if d != d:
                return rows, False
            if k == 0 or d < best:
                rows[i], best = k, d
    return rows, True


@numba.njit(cache=True, nogil=True)
def _clip(x: float, low: float, high: float) -> float:
    """``np.clip`` of a float64 array, element by element: numpy's ``min(max(x, low), high)``
    with its NaN rule (a NaN `x` stays) and its ties (``a > b ? a : b``)."""
    x = x if x != x else (x if x > low else low)
    return x if x != x else (x if x < high else high)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def steering(frames: np.ndarray, lane_heading: np.ndarray, position: np.ndarray,
             speed: np.ndarray, heading: np.ndarray, constants: np.ndarray) -> np.ndarray:
    """highway-env's ``ControlledVehicle.steering_control`` of each vehicle i toward the straight
    lane ``frames[i]`` (heading ``lane_heading[i]``), its constants ``constants[i]``
    (KP_LATERAL, KP_HEADING, LENGTH, MAX_STEERING_ANGLE): ``not_zero``, the clips, ``wrap_to_pi``'s
    remainder and the C library's ``asin``, ``tan`` and ``atan`` (numpy's, on the pinned code
    path) in its order."""
    out = np.empty(len(position))
    for i in range(len(position)):
        d0, d1 = position[i, 0] - frames[i, 0], position[i, 1] - frames[i, 1]
        lateral = d0 * frames[i, 4] + d1 * frames[i, 5]
        not_zero = _not_zero(speed[i])
        lateral_speed_command = -constants[i, 0] * lateral
        heading_command = np.arcsin(_clip(lateral_speed_command / not_zero, -1.0, 1.0))
        heading_ref = lane_heading[i] + _clip(heading_command, -np.pi / 4, np.pi / 4)
        heading_rate_command = constants[i, 1] * (
            ((heading_ref - heading[i] + np.pi) % (2 * np.pi)) - np.pi)
        slip_angle = np.arcsin(_clip(constants[i, 2] / 2 / not_zero * heading_rate_command,
                                     -1.0, 1.0))
        out[i] = _clip(np.arctan(2 * np.tan(slip_angle)), -constants[i, 3], constants[i, 3])
    return out


@numba.njit(cache=True, nogil=True)
def neighbours(s: np.ndarray, on: np.ndarray, ego: np.ndarray,
               rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each query q, among the vehicles j != ``ego[q]`` on lane row ``rows[q]``
    (``on[row, j]``, coordinates ``s[row, j]``): the front one, the nearest with ``s >=`` the
    ego's (the last of equals), and the rear one, the nearest with ``s <`` the ego's (the first
    of equals); -1 for none. NaN coordinates compare false, so are neither."""
    count = s.shape[1]
    front = np.full(len(ego), -1, dtype=np.int64)
    rear = np.full(len(ego), -1, dtype=np.int64)
    for q in range(len(ego)):
        row, e = rows[q], ego[q]
        own = s[row, e]
        for j in range(count):
            if j == e or not on[row, j]:
                continue
            s_j = s[row, j]
            if own <= s_j and (front[q] < 0 or s_j <= s[row, front[q]]):
                front[q] = j
            if s_j < own and (rear[q] < 0 or s_j > s[row, rear[q]]):
                rear[q] = j
    return front, rear


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _not_zero(x: float, eps: float = 1e-2) -> float:
    """highway-env's ``utils.not_zero``."""
    if abs(x) > eps:
        return x
    return eps if x >= 0 else -eps


@numba.njit(cache=True, nogil=True, error_model="numpy")
def accelerations(speed: np.ndarray, wanted: np.ndarray, s: np.ndarray, lane_row: np.ndarray,
                  velocity: np.ndarray, direction: np.ndarray, constants: np.ndarray,
                  ego: np.ndarray, front: np.ndarray) -> np.ndarray:
    """``IDMVehicle.acceleration(ego_vehicle, front_vehicle)`` for each query q: the vehicle
    ``ego[q]`` (-1: none, 0) with the IDM constants ``constants[q]`` (COMFORT_ACC_MAX,
    COMFORT_ACC_MIN, DELTA, DISTANCE_WANTED, TIME_WANTED) behind ``front[q]`` (-1: no gap term),
    the gap measured along the ego's lane row. ``np.power(x, 2)`` of a Python 2 is numpy's
    square, ``x * x`` (the C library's ``pow`` differs from it in about one input in a
    thousand); ``np.power`` by the array of DELTAs is ``pow``."""
    acc = np.zeros(len(ego))
    for q in range(len(ego)):
        e, f = ego[q], front[q]
        if e < 0:
            continue
        comfort, comfort_min, delta = constants[q, 0], constants[q, 1], constants[q, 2]
        v = speed[e]
        a = comfort * (1 - ((0.0 if 0 > v else v) / abs(_not_zero(wanted[e]))) ** delta)
        if f >= 0:
            row = lane_row[e]
            d = s[row, f] - s[row, e]
            dv = ((velocity[e, 0] - velocity[f, 0]) * direction[e, 0]
                  + (velocity[e, 1] - velocity[f, 1]) * direction[e, 1])
            gap = (constants[q, 3] + v * constants[q, 4]
                   + v * dv / (2 * np.sqrt(-comfort * comfort_min)))
            ratio = gap / _not_zero(d)
            a = a - comfort * (ratio * ratio)
        acc[q] = a
    return acc


@numba.njit(cache=True, nogil=True)
def near_pairs(position: np.ndarray, diagonal: np.ndarray, speed: np.ndarray, dt: float,
               tested: np.ndarray) -> np.ndarray:
    """The pairs (i, j), i < j, rows in ascending order, with ``tested[i, j]`` that are not
    provably apart: ``|p_j - p_i|`` (a plain sum of squares) is not above the spherical bound
    ``(d_i + d_j) / 2 + v_i dt`` by a relative margin of 1e-9 (NaN: kept)."""
    n = len(position)
    out = np.empty((n * (n - 1) // 2, 2), dtype=np.int64)
    k = 0
    for i in range(n):
        for j in range(i + 1, n):
            if not tested[i, j]:
                continue
            d0 = position[j, 0] - position[i, 0]
            d1 = position[j, 1] - position[i, 1]
            distance = np.sqrt(d0 * d0 + d1 * d1)
            bound = (diagonal[i] + diagonal[j]) / 2 + speed[i] * dt
            if not distance > bound * (1 + 1e-9) + 1e-9:
                out[k, 0], out[k, 1] = i, j
                k += 1
    return out[:k]
