"""highway-env with placed start states: registered subclasses, never an edited package.

``CoverageHighwayFast-v0`` / ``CoverageHighway-v0`` subclass highway-env's ``highway-fast-v0`` /
``highway-v0`` and override ``_create_vehicles`` (the extension point highway-env's maintainers
recommend) so that ``reset(options={"start_state": s})`` places the V observed vehicles as
`replication.envs.adapters.HighwayAdapter` describes. Without that option they are highway-env
unchanged (tested bitwise). Their simulation step runs highway-env's code through the exact
rewrites of `replication.fast.highway`.
"""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym
import numpy as np

from replication.envs.adapters import HIGHWAY_IDS, HighwayAdapter, check_start, highway_box
from replication.fast.highway import speed_up

__all__ = ["HIGHWAY_IDS", "MIN_GAP_LENGTHS", "repair_spacing", "make_highway",
           "render_highway_start"]

MIN_GAP_LENGTHS = 3.0
"""Least centre-to-centre gap of two placed vehicles in one lane, in vehicle lengths (15 m: 10 m
bumper to bumper, so an ego closing at the largest initial speed difference, about 4 m/s, can
still brake in the first 1 s step)."""


def repair_spacing(dx: Any, lanes: Any, ego_lane: int, min_gap: float) -> np.ndarray:
    """Longitudinal offsets (n,) from the ego, moved as little as this rule allows so that any two
    vehicles in one lane (the ego at offset 0 in `ego_lane` included) are at least `min_gap`
    apart: in each lane, vehicles ahead of the ego (or all, in a lane without it) are swept
    forward from the rearmost, vehicles behind it swept backward from the ego. The ego never
    moves; the order of vehicles within a lane is kept."""
    dx = np.asarray(dx, dtype=np.float64).copy()
    lanes = np.asarray(lanes)
    for lane in np.unique(lanes):
        idx = np.flatnonzero(lanes == lane)
        idx = idx[np.argsort(dx[idx], kind="stable")]
        if lane == ego_lane:
            sweeps = [(idx[dx[idx] >= 0], 0.0, 1.0), (idx[dx[idx] < 0][::-1], 0.0, -1.0)]
        else:
            sweeps = [(idx, -np.inf, 1.0)]
        for order, previous, sign in sweeps:
            for i in order:
                dx[i] = sign * max(sign * dx[i], sign * previous + min_gap)
                previous = dx[i]
    return dx




class _PlacedStartMixin:
    """Adds ``reset(options={"start_state": s})`` to a highway-env ``HighwayEnv``."""

    _start_request: np.ndarray | None = None
    applied_start: np.ndarray | None = None
    """The abstraction of the latest placed start, after rounding lanes and repairing gaps."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        request = options.pop("start_state", None)
        self.applied_start = None
        if request is not None:
            self._start_request = check_start(request, HighwayAdapter(*highway_box(self)))
        try:
            obs, info = super().reset(seed=seed, options=options or None)
        finally:
            self._start_request = None
        if self.applied_start is not None:
            info = {**info, "start_state": self.applied_start.copy()}
        return obs, info

    def define_spaces(self) -> None:
        """highway-env's spaces, the observation sped up (`replication.fast.highway`)."""
        super().define_spaces()
        speed_up(self, "observation")

    def _create_road(self) -> None:
        """highway-env's road, sped up (`replication.fast.highway`)."""
        super()._create_road()
        speed_up(self, "road")

    def _create_vehicles(self) -> None:
        """highway-env's vehicles, or the placed start's; then sped up
        (`replication.fast.highway`)."""
        if self._start_request is None:
            super()._create_vehicles()
        else:
            self._create_placed_vehicles()
        speed_up(self, "vehicles")

    def _create_placed_vehicles(self) -> None:
        from highway_env import utils
        from highway_env.envs.highway_env import HighwayEnvFast
        from highway_env.vehicle.kinematics import Vehicle

        adapter = HighwayAdapter(*highway_box(self))
        start = self._start_request
        ego_lane = adapter.lane_of(start[0])
        lanes = np.array([adapter.lane_of(v) for v in start[2::2]])
        dx = repair_spacing(start[1::2], lanes, ego_lane, MIN_GAP_LENGTHS * Vehicle.LENGTH)

        road = self.road
        ego = Vehicle.create_random(road, speed=25.0, lane_id=ego_lane,
                                    spacing=self.config["ego_spacing"])
        ego = self.action_type.vehicle_class(road, ego.position, ego.heading, ego.speed)
        self.controlled_vehicles = [ego]
        road.vehicles.append(ego)
        other_type = utils.class_from_path(self.config["other_vehicles_type"])
        lane_from, lane_to = ego.lane_index[:2]
        for offset, lane_id in zip(dx, lanes):
            lane = road.network.get_lane((lane_from, lane_to, int(lane_id)))
            speed = road.np_random.uniform(0.7 * lane.speed_limit, 0.8 * lane.speed_limit)
            x = ego.position[0] + offset
            vehicle = other_type(road, lane.position(x, 0), lane.heading_at(x), speed)
            vehicle.randomize_behavior()
            road.vehicles.append(vehicle)
        for _ in range(self.config["vehicles_count"] - (adapter.vehicles - 1)):
            vehicle = other_type.create_random(road, spacing=1 / self.config["vehicles_density"])
            vehicle.randomize_behavior()
            road.vehicles.append(vehicle)
        if isinstance(self, HighwayEnvFast):  # as HighwayEnvFast._create_vehicles does
            for vehicle in road.vehicles:
                if vehicle not in self.controlled_vehicles:
                    vehicle.check_collisions = False
        applied = [float(ego_lane)]
        for offset, lane_id in zip(dx, lanes):
            applied += [float(offset), float(lane_id)]
        self.applied_start = np.array(applied)


def _placed_class(base_path: str):
    module, name = base_path.rsplit(":", 1)
    base = getattr(importlib.import_module(module), name)
    return type(f"Placed{name}", (_PlacedStartMixin, base), {"__module__": __name__})


PlacedHighwayEnvFast = _placed_class("highway_env.envs.highway_env:HighwayEnvFast")
PlacedHighwayEnv = _placed_class("highway_env.envs.highway_env:HighwayEnv")

for _id, _cls in ((HIGHWAY_IDS["highway-fast-v0"], PlacedHighwayEnvFast),
                  (HIGHWAY_IDS["highway-v0"], PlacedHighwayEnv)):
    if _id not in gym.registry:
        gym.register(id=_id, entry_point=f"{__name__}:{_cls.__name__}")


def make_highway(
    env_id: str = "highway-fast-v0", config: dict | None = None, **kwargs: Any
) -> tuple[gym.Env, HighwayAdapter]:
    """The start-placing version of highway-env's `env_id` (a key of `HIGHWAY_IDS`) with `config`
    overrides, and its adapter."""
    if env_id not in HIGHWAY_IDS:
        raise ValueError(f"unknown highway env {env_id!r}: choose one of {sorted(HIGHWAY_IDS)}")
    env = gym.make(HIGHWAY_IDS[env_id], config=config or {}, **kwargs)
    return env, HighwayAdapter.from_env(env)


def render_highway_start(env_id: str = "highway-fast-v0", start: Any = None,
                         seed: int = 0) -> np.ndarray:
    """An RGB frame (H, W, 3) of a highway start: highway-env's own (``start=None``) or one
    placed by the adapter. Rendered headless with ``render_mode="rgb_array"`` (do not set
    ``SDL_VIDEODRIVER=dummy``: highway-env's viewer then draws nothing)."""
    env, adapter = make_highway(env_id, render_mode="rgb_array")
    try:
        if start is None:
            env.reset(seed=seed)
        else:
            adapter.reset(env, start, seed=seed)
        frame = env.render()
    finally:
        env.close()
    if frame is None or frame.ndim != 3 or frame.std() == 0:
        raise RuntimeError("highway-env rendered a blank frame (is SDL_VIDEODRIVER=dummy set?)")
    return np.asarray(frame)
