"""Applying start states to the real environments, and the wrapper that closes the loop.

No physics is rewritten: CartPole is gymnasium's ``CartPole-v1`` and highway driving is
highway-env's own ``HighwayEnv``/``HighwayEnvFast``.

* `CartPoleAdapter`: the abstraction is (cart position, pole angle) inside the termination
  bounds read from the env (``x_threshold``, ``theta_threshold_radians``); velocities are drawn as
  CartPole draws them by default (uniform in +-0.05); the start is applied by setting
  ``env.unwrapped.state`` after a normal reset.
* `HighwayAdapter` with the registered ids ``CoverageHighwayFast-v0`` / ``CoverageHighway-v0``
  (subclasses of highway-env's ``highway-fast-v0`` / ``highway-v0`` that override
  ``_create_vehicles``, the extension point highway-env's maintainers recommend). See
  `HighwayAdapter` for the abstraction, its box and the placement rules.
* `StartStateWrapper`: a ``gymnasium.Wrapper`` that asks a selector for a start at every reset
  (also the automatic resets of vector envs) and reports the episode return back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from replication.starts import UniformStartSelector

__all__ = [
    "StartStateAdapter",
    "CartPoleAdapter",
    "HighwayAdapter",
    "HIGHWAY_IDS",
    "repair_spacing",
    "StartStateWrapper",
    "random_rollout_states",
    "random_policy_episodes",
    "render_highway_start",
    "make_cartpole",
    "make_highway",
]


class StartStateAdapter(Protocol):
    """How a start state in an abstraction box is applied to one kind of environment."""

    names: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray
    root: np.ndarray

    def reset(
        self, env: gym.Env, start: np.ndarray, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[Any, dict]:
        """Reset `env` and apply `start`; the info holds ``"start_state"``, the start applied."""


def _check_start(start: Any, adapter: StartStateAdapter) -> np.ndarray:
    start = np.atleast_1d(np.asarray(start, dtype=np.float64))
    if start.shape != adapter.low.shape:
        raise ValueError(
            f"start_state must have shape {adapter.low.shape} ({', '.join(adapter.names)}), "
            f"got {start.shape}"
        )
    if not np.all(np.isfinite(start)):
        raise ValueError(f"start_state must be finite, got {start}")
    outside = (start < adapter.low) | (start > adapter.high)
    if outside.any():
        i = int(np.flatnonzero(outside)[0])
        raise ValueError(
            f"start_state component {adapter.names[i]}={start[i]} lies outside "
            f"[{adapter.low[i]}, {adapter.high[i]}]"
        )
    return start


# ----------------------------------------------------------------------------- CartPole


@dataclass(frozen=True)
class CartPoleAdapter:
    """Start states (x, theta) for gymnasium's CartPole, inside its termination bounds."""

    x_threshold: float = 2.4
    theta_threshold: float = 12 * 2 * np.pi / 360
    names: tuple[str, ...] = ("x", "theta")

    @classmethod
    def from_env(cls, env: gym.Env) -> "CartPoleAdapter":
        u = env.unwrapped
        return cls(float(u.x_threshold), float(u.theta_threshold_radians))

    @property
    def low(self) -> np.ndarray:
        return -self.high

    @property
    def high(self) -> np.ndarray:
        return np.array([self.x_threshold, self.theta_threshold])

    @property
    def root(self) -> np.ndarray:
        """CartPole's own start: the centre of the box."""
        return np.zeros(2)

    def abstraction(self, observations: Any) -> np.ndarray:
        """(x, theta) of observations (..., 4)."""
        observations = np.asarray(observations)
        return observations[..., [0, 2]].astype(np.float64)

    def reset(
        self, env: gym.Env, start: Any, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        start = _check_start(start, self)
        _, info = env.reset(seed=seed, options=options)
        u = env.unwrapped
        state = np.array(u.state, dtype=np.float64)  # velocities as CartPole drew them
        state[0], state[2] = start
        u.state = state
        return np.array(state, dtype=np.float32), {**info, "start_state": start}


def make_cartpole(**kwargs: Any) -> tuple[gym.Env, CartPoleAdapter]:
    """``gym.make("CartPole-v1", **kwargs)`` and its adapter."""
    env = gym.make("CartPole-v1", **kwargs)
    return env, CartPoleAdapter.from_env(env)


# ----------------------------------------------------------------------------- highway-env


def repair_spacing(
    dx: Any, lanes: Any, ego_lane: int, min_gap: float
) -> np.ndarray:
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
            ahead, behind = idx[dx[idx] >= 0], idx[dx[idx] < 0][::-1]
            previous = 0.0
            for i in ahead:
                dx[i] = max(dx[i], previous + min_gap)
                previous = dx[i]
            previous = 0.0
            for i in behind:
                dx[i] = min(dx[i], previous - min_gap)
                previous = dx[i]
        else:
            previous = -np.inf
            for i in idx:
                dx[i] = max(dx[i], previous + min_gap)
                previous = dx[i]
    return dx


MIN_GAP_LENGTHS = 3.0
"""Least centre-to-centre gap of two placed vehicles in one lane, in vehicle lengths (15 m: 10 m
bumper to bumper, so an ego closing at the largest initial speed difference, about 4 m/s, can
still brake in the first 1 s step)."""


def _highway_box(env: Any) -> tuple[int, int, float, float]:
    """(V, lanes, dx_low, dx_high) of an unwrapped highway-env env (see `HighwayAdapter`)."""
    from highway_env.envs.common.abstract import AbstractEnv
    from highway_env.envs.common.observation import KinematicObservation
    from highway_env.vehicle.kinematics import Vehicle

    config, observation = env.config, env.observation_type
    if not isinstance(observation, KinematicObservation):
        raise ValueError(
            f"start placement needs a Kinematics observation, got {config['observation']}"
        )
    if config.get("controlled_vehicles", 1) != 1:
        raise ValueError(
            f"start placement supports one controlled vehicle, got {config['controlled_vehicles']}"
        )
    vehicles = int(observation.vehicles_count)
    others = vehicles - 1
    if others < 1 or others > config["vehicles_count"]:
        raise ValueError(
            f"observation vehicles_count {vehicles} needs 1 <= {others} <= vehicles_count "
            f"{config['vehicles_count']} other vehicles"
        )
    # Without see_behind the observation keeps only vehicles whose lane distance exceeds
    # -2 vehicle lengths; 1.5 lengths behind keeps a placed vehicle visible.
    dx_low = -AbstractEnv.PERCEPTION_DISTANCE / 2 if observation.see_behind else (
        -1.5 * Vehicle.LENGTH
    )
    return vehicles, int(config["lanes_count"]), dx_low, AbstractEnv.PERCEPTION_DISTANCE / 2


@dataclass(frozen=True)
class HighwayAdapter:
    """Start states for highway-env: where the V observed vehicles begin.

    The abstraction has ``2V - 1`` components: the ego's lane, then for each of the other V - 1
    vehicles its longitudinal offset from the ego ``dx`` [m] and its lane. The ego's own
    longitudinal position is the origin: the road is straight and translation-invariant, and
    highway-env draws it as usual. Box, from the env config:

    * lanes: ``[0, lanes_count - 1]`` in lane units (continuous for the RRT); a lateral value is
      rounded to the nearest lane and the vehicle starts centred in it, as highway-env starts
      vehicles;
    * dx: ``[-1.5 vehicle lengths, PERCEPTION_DISTANCE / 2]`` = [-7.5, 100] m: the observation
      (without ``see_behind``) drops vehicles more than 2 lengths behind the ego, and half the
      perception distance keeps the placed vehicles the nearest ones, which the observation lists
      first. With ``see_behind`` the lower bound is ``-PERCEPTION_DISTANCE / 2``.

    Placement rules: same-lane vehicles are kept `MIN_GAP_LENGTHS` vehicle lengths (15 m, centre to
    centre) apart by `repair_spacing`, so no vehicle starts in or right before a collision (a
    vehicle pushed more than 2 lengths behind the ego then leaves the observation); speeds and driver
    behaviour are drawn as highway-env draws them (ego 25 m/s; others uniform in
    0.7-0.8 x the speed limit, ``randomize_behavior``); the remaining ``vehicles_count - (V - 1)``
    vehicles are then created by highway-env's own ``create_random``, which places each one ahead
    of every vehicle already on the road.
    """

    vehicles: int = 5
    lanes: int = 3
    dx_low: float = -7.5
    dx_high: float = 100.0

    @classmethod
    def from_env(cls, env: gym.Env) -> "HighwayAdapter":
        return cls(*_highway_box(env.unwrapped))

    @property
    def names(self) -> tuple[str, ...]:
        out = ["ego_lane"]
        for i in range(1, self.vehicles):
            out += [f"v{i}_dx", f"v{i}_lane"]
        return tuple(out)

    @property
    def low(self) -> np.ndarray:
        return np.array([0.0] + [self.dx_low, 0.0] * (self.vehicles - 1))

    @property
    def high(self) -> np.ndarray:
        top = float(self.lanes - 1)
        return np.array([top] + [self.dx_high, top] * (self.vehicles - 1))

    @property
    def root(self) -> np.ndarray:
        """A start like highway-env's own: the ego in the middle lane, the others ahead of it at
        evenly spread offsets, lanes cycling."""
        middle = float((self.lanes - 1) // 2)
        out = [middle]
        for i in range(1, self.vehicles):
            out += [self.dx_high * i / self.vehicles, float((i - 1) % self.lanes)]
        return np.array(out)

    def reset(
        self, env: gym.Env, start: Any, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        start = _check_start(start, self)
        return env.reset(seed=seed, options={**(options or {}), "start_state": start})


class _PlacedStartMixin:
    """Adds ``reset(options={"start_state": s})`` to a highway-env ``HighwayEnv`` (see
    `HighwayAdapter` for the meaning of ``s``). Without that option it is highway-env unchanged."""

    _start_request: np.ndarray | None = None
    applied_start: np.ndarray | None = None
    """The abstraction of the latest placed start, after rounding lanes and repairing gaps."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        request = options.pop("start_state", None)
        self.applied_start = None
        if request is not None:
            adapter = HighwayAdapter(*_highway_box(self))
            self._start_request = _check_start(request, adapter)
        try:
            obs, info = super().reset(seed=seed, options=options or None)
        finally:
            self._start_request = None
        if self.applied_start is not None:
            info = {**info, "start_state": self.applied_start.copy()}
        return obs, info

    def _create_vehicles(self) -> None:
        if self._start_request is None:
            return super()._create_vehicles()
        from highway_env import utils
        from highway_env.envs.highway_env import HighwayEnvFast
        from highway_env.vehicle.kinematics import Vehicle

        vehicles, lanes_count, _, _ = _highway_box(self)
        start = self._start_request
        lane_of = lambda value: int(np.clip(np.rint(value), 0, lanes_count - 1))  # noqa: E731
        ego_lane = lane_of(start[0])
        dx, lanes = start[1::2], np.array([lane_of(v) for v in start[2::2]])
        dx = repair_spacing(dx, lanes, ego_lane, MIN_GAP_LENGTHS * Vehicle.LENGTH)

        road = self.road
        ego = Vehicle.create_random(
            road, speed=25.0, lane_id=ego_lane, spacing=self.config["ego_spacing"]
        )
        ego = self.action_type.vehicle_class(road, ego.position, ego.heading, ego.speed)
        self.controlled_vehicles = [ego]
        road.vehicles.append(ego)
        x0 = ego.position[0]
        other_type = utils.class_from_path(self.config["other_vehicles_type"])
        lane_from, lane_to = ego.lane_index[:2]
        for offset, lane_id in zip(dx, lanes):
            lane = road.network.get_lane((lane_from, lane_to, int(lane_id)))
            speed = road.np_random.uniform(0.7 * lane.speed_limit, 0.8 * lane.speed_limit)
            x = x0 + offset
            vehicle = other_type(road, lane.position(x, 0), lane.heading_at(x), speed)
            vehicle.randomize_behavior()
            road.vehicles.append(vehicle)
        for _ in range(self.config["vehicles_count"] - (vehicles - 1)):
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
    import importlib

    base = getattr(importlib.import_module(module), name)
    return type(f"Placed{name}", (_PlacedStartMixin, base), {"__module__": __name__})


HIGHWAY_IDS = {
    "highway-fast-v0": "CoverageHighwayFast-v0",
    "highway-v0": "CoverageHighway-v0",
}
"""highway-env id -> the id of its start-placing subclass registered by this module."""

PlacedHighwayEnvFast = _placed_class("highway_env.envs.highway_env:HighwayEnvFast")
PlacedHighwayEnv = _placed_class("highway_env.envs.highway_env:HighwayEnv")

for _id, _cls in (("CoverageHighwayFast-v0", PlacedHighwayEnvFast),
                  ("CoverageHighway-v0", PlacedHighwayEnv)):
    if _id not in gym.registry:
        gym.register(id=_id, entry_point=f"{__name__}:{_cls.__name__}")


def make_highway(
    env_id: str = "highway-fast-v0", config: dict | None = None, **kwargs: Any
) -> tuple[gym.Env, HighwayAdapter]:
    """The start-placing version of highway-env's `env_id` (``highway-fast-v0`` or
    ``highway-v0``) with `config` overrides, and its adapter."""
    if env_id not in HIGHWAY_IDS:
        raise ValueError(f"unknown highway env {env_id!r}: choose one of {sorted(HIGHWAY_IDS)}")
    env = gym.make(HIGHWAY_IDS[env_id], config=config or {}, **kwargs)
    return env, HighwayAdapter.from_env(env)


# ----------------------------------------------------------------------------- the wrapper


class StartStateWrapper(gym.Wrapper):
    """Choose each episode's start with a selector and report the episode's return back to it.

    At every reset (including the automatic resets of SB3's VecEnv and gymnasium's vector envs,
    which pass no options) the wrapper calls ``selector.propose()``, applies the start through
    `adapter`, and at the episode's end calls ``selector.report(start, episode_return)``.
    ``reset(options={"start_state": s})`` applies an explicit start instead and reports nothing
    (for evaluation).

    The wrapper is stateful by design: every reset advances the selector, so two
    ``reset(seed=123)`` calls give different starts. ``seed`` seeds the environment (velocities,
    traffic), not the selector, which is seeded when it is built. Spaces and the step signature
    are gymnasium's, unchanged. The info of ``reset`` holds ``start_state`` (the start applied)
    and ``start_source`` (``"selector"`` or ``"explicit"``).
    """

    def __init__(self, env: gym.Env, selector: Any, adapter: StartStateAdapter) -> None:
        super().__init__(env)
        for method in ("propose", "report"):
            if not callable(getattr(selector, method, None)):
                raise TypeError(f"selector must have a .{method}() method, got {selector!r}")
        if hasattr(selector, "low") and (
            np.shape(selector.low) != adapter.low.shape
            or not np.allclose(selector.low, adapter.low)
            or not np.allclose(selector.high, adapter.high)
        ):
            raise ValueError(
                f"selector box [{selector.low}, {selector.high}] differs from the adapter's "
                f"[{adapter.low}, {adapter.high}]"
            )
        self.selector = selector
        self.adapter = adapter
        self._start: np.ndarray | None = None
        self._return = 0.0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        explicit = options.pop("start_state", None)
        if explicit is not None:
            start, source, self._start = explicit, "explicit", None
        else:
            start = self._start = self.selector.propose()
            source = "selector"
        self._return = 0.0
        obs, info = self.adapter.reset(self.env, start, seed=seed, options=options or None)
        return obs, {**info, "start_source": source}

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._return += float(reward)
        if (terminated or truncated) and self._start is not None:
            self.selector.report(self._start, self._return)
            info = {**info, "reported_return": self._return}
            self._start = None
        return obs, reward, terminated, truncated, info


# ----------------------------------------------------------------------------- reference sample


def random_rollout_states(
    env: gym.Env, adapter: StartStateAdapter, n_states: int, seed: int
) -> np.ndarray:
    """`n_states` observations (n, obs_dim) of random-policy rollouts whose starts are drawn
    uniformly over the adapter's whole box: a sample of the state space that no compared method
    produced, for fitting a reference t-SNE map."""
    if n_states < 1:
        raise ValueError(f"n_states must be positive, got {n_states}")
    from replication.seeding import int_seed

    wrapped = StartStateWrapper(env, UniformStartSelector(adapter.low, adapter.high,
                                                          seed=int_seed(seed, "reference/starts")),
                                adapter)
    wrapped.action_space.seed(int_seed(seed, "reference/actions"))
    out = []
    obs, _ = wrapped.reset(seed=int_seed(seed, "reference/env"))
    while len(out) < n_states:
        out.append(np.asarray(obs, dtype=np.float64).ravel())
        obs, _, terminated, truncated, _ = wrapped.step(wrapped.action_space.sample())
        if terminated or truncated:
            obs, _ = wrapped.reset()
    return np.asarray(out)


def random_policy_episodes(env: gym.Env, episodes: int, seed: int) -> list[np.ndarray]:
    """Observations of `episodes` random-policy episodes of `env` (wrapped or not), one array
    (T_i, obs_dim) per episode; the env is reset with a seed drawn from `seed`'s streams."""
    if episodes < 1:
        raise ValueError(f"episodes must be positive, got {episodes}")
    from replication.seeding import int_seed

    env.action_space.seed(int_seed(seed, "random-policy/actions"))
    out, current = [], []
    obs, _ = env.reset(seed=int_seed(seed, "random-policy/env"))
    while len(out) < episodes:
        current.append(np.asarray(obs, dtype=np.float64).ravel())
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            out.append(np.asarray(current))
            current = []
            if len(out) < episodes:
                obs, _ = env.reset()
    return out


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
