"""Start-state adapters: for one kind of environment, everything about its start states.

An adapter is the single owner of an environment's start-state rules: the abstraction's names and
box, the root (the env's own start in the abstraction), the env's default start distribution, how
a start becomes a full state, and the abstraction of a scene. Tasks, the gymnasium wrapper, the
evaluation and the reference sample all go through it. No physics is rewritten: CartPole is
gymnasium's ``CartPole-v1`` and highway driving highway-env's own ``HighwayEnv``.

* `CartPoleAdapter`: (cart position, pole angle) inside the termination bounds read from the env;
  velocities as CartPole draws them (uniform in +-`CARTPOLE_START_HALF_WIDTH`).
* `HighwayAdapter`: where the V observed vehicles begin (see its docstring); the start-placing
  highway-env subclasses that apply it live in `replication.envs.highway`.
* `ClassicControlAdapter`: gymnasium classic-control tasks whose state is ``env.unwrapped.state``
  after a reset (`CLASSIC_IDS`: MountainCar-v0, Acrobot-v1): some state components set to the
  start, the rest as the env drew them, the observation from the env's own code.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from replication.validation import check_point

__all__ = ["StartStateAdapter", "check_start", "CARTPOLE_START_HALF_WIDTH", "CartPoleAdapter",
           "make_cartpole", "HIGHWAY_IDS", "HighwayAdapter", "highway_box", "CLASSIC_IDS",
           "ClassicControlAdapter", "classic_adapter", "make_classic"]

HIGHWAY_IDS = {
    "highway-fast-v0": "CoverageHighwayFast-v0",
    "highway-v0": "CoverageHighway-v0",
}
"""highway-env id -> the id of its start-placing subclass (registered by `replication.envs.highway`):
the one list of supported highway ids."""


class StartStateAdapter(Protocol):
    """How start states in an abstraction box are applied to one kind of environment."""

    names: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray
    root: np.ndarray

    def reset(
        self, env: gym.Env, start: np.ndarray, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[Any, dict]:
        """Reset `env` and apply `start`; the info holds ``"start_state"``, the start applied."""


def check_start(start: Any, adapter: StartStateAdapter) -> np.ndarray:
    """`start` as a float array inside the adapter's box, or a ValueError naming the component."""
    return check_point(start, adapter.low, adapter.high, "start_state", tuple(adapter.names))


def _reset_and_set(env: gym.Env, start: np.ndarray, columns: tuple[int, ...],
                   seed: int | None, options: dict | None) -> dict:
    """Reset `env`, then set components `columns` of ``env.unwrapped.state`` to `start` (the
    others as the env drew them); the reset's info."""
    _, info = env.reset(seed=seed, options=options)
    u = env.unwrapped
    state = np.array(u.state, dtype=np.float64)
    state[list(columns)] = start
    u.state = state
    return info


# ----------------------------------------------------------------------------- CartPole

CARTPOLE_START_HALF_WIDTH = 0.05
"""CartPole-v1 draws each of its four state components uniformly in +-0.05 at reset (gymnasium
``CartPoleEnv.reset``: ``maybe_parse_reset_bounds(options, -0.05, 0.05)``)."""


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
        return np.asarray(observations)[..., [0, 2]].astype(np.float64)

    def full_states(self, starts: Any, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
        """Full states (n, 4) drawn from CartPole's default start distribution with `rng`, then
        (x, theta) set to `starts` (n, 2); ``starts=None`` keeps the default draw (give `n`)."""
        if starts is None:
            if n is None:
                raise ValueError("full_states needs `n` when no starts are given")
            return rng.uniform(-CARTPOLE_START_HALF_WIDTH, CARTPOLE_START_HALF_WIDTH, size=(n, 4))
        starts = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
        states = rng.uniform(-CARTPOLE_START_HALF_WIDTH, CARTPOLE_START_HALF_WIDTH,
                             size=(len(starts), 4))
        states[:, 0], states[:, 2] = starts[:, 0], starts[:, 1]
        return states

    def reset(
        self, env: gym.Env, start: Any, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        start = check_start(start, self)
        info = _reset_and_set(env, start, (0, 2), seed, options)  # velocities as CartPole drew
        return np.array(env.unwrapped.state, dtype=np.float32), {**info, "start_state": start}


def make_cartpole(**kwargs: Any) -> tuple[gym.Env, CartPoleAdapter]:
    """``gym.make("CartPole-v1", **kwargs)`` and its adapter."""
    env = gym.make("CartPole-v1", **kwargs)
    return env, CartPoleAdapter.from_env(env)


# ----------------------------------------------------------------------------- highway-env


def highway_box(env: Any) -> tuple[int, int, float, float]:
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
      rounded to the nearest lane (`lane_of`) and the vehicle starts centred in it, as
      highway-env starts vehicles;
    * dx: ``[-1.5 vehicle lengths, PERCEPTION_DISTANCE / 2]`` = [-7.5, 100] m: the observation
      (without ``see_behind``) drops vehicles more than 2 lengths behind the ego, and half the
      perception distance keeps the placed vehicles the nearest ones, which the observation lists
      first. With ``see_behind`` the lower bound is ``-PERCEPTION_DISTANCE / 2``.

    Placement (`replication.envs.highway`): same-lane vehicles are kept `MIN_GAP_LENGTHS` vehicle
    lengths apart by `repair_spacing`; speeds and driver behaviour are drawn as highway-env draws
    them; the remaining vehicles come from highway-env's own ``create_random``.
    """

    vehicles: int = 5
    lanes: int = 3
    dx_low: float = -7.5
    dx_high: float = 100.0

    @classmethod
    def from_env(cls, env: gym.Env) -> "HighwayAdapter":
        return cls(*highway_box(env.unwrapped))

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

    def lane_of(self, value: float) -> int:
        """The lane a continuous lateral value starts in (nearest, inside the road)."""
        return int(np.clip(np.rint(value), 0, self.lanes - 1))

    def scene(self, env: gym.Env) -> np.ndarray:
        """The abstraction of `env`'s current scene: ego lane, then (dx, lane) of the vehicles the
        observation lists, nearest first (NaN where fewer vehicles are perceived)."""
        from highway_env.envs.common.abstract import AbstractEnv

        u = env.unwrapped
        ego = u.vehicle
        others = u.road.close_vehicles_to(
            ego, AbstractEnv.PERCEPTION_DISTANCE, count=self.vehicles - 1,
            see_behind=u.observation_type.see_behind, sort=True,
        )
        out = [float(ego.lane_index[2])]
        for v in others:
            out += [float(v.position[0] - ego.position[0]), float(v.lane_index[2])]
        out += [np.nan] * (len(self.low) - len(out))
        return np.array(out)

    def reset(
        self, env: gym.Env, start: Any, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        start = check_start(start, self)
        return env.reset(seed=seed, options={**(options or {}), "start_state": start})


# ----------------------------------------------------------------------------- classic control

CLASSIC_IDS = {"mountaincar": "MountainCar-v0", "acrobot": "Acrobot-v1"}
"""Project env name -> gymnasium id of the classic-control tasks with settable states."""


@dataclass(frozen=True)
class ClassicControlAdapter:
    """Start states for a gymnasium classic-control env whose state vector is
    ``env.unwrapped.state`` after a reset: components `columns` of the state are set to the
    start, the others keep the env's own draw; the observation comes from the env's own
    observation code (``_get_obs``: Pendulum; ``_get_ob``: Acrobot) or is the state itself
    (MountainCar). Physics, termination and time limit stay gymnasium's."""

    env_id: str
    names: tuple[str, ...]
    box_low: tuple[float, ...]
    box_high: tuple[float, ...]
    start_root: tuple[float, ...]
    columns: tuple[int, ...]
    reads: tuple[Any, ...] = ()
    """Where an observation shows each start component: an index, or a pair (cos index, sin
    index) for an angle the observation gives as its cosine and sine (empty: at `columns`, the
    observation being the state)."""

    @property
    def low(self) -> np.ndarray:
        return np.array(self.box_low, dtype=np.float64)

    @property
    def high(self) -> np.ndarray:
        return np.array(self.box_high, dtype=np.float64)

    @property
    def root(self) -> np.ndarray:
        """The centre of the env's own start distribution, in the abstraction."""
        return np.array(self.start_root, dtype=np.float64)

    @property
    def periodic(self) -> tuple[bool, ...]:
        """Which components are angles (compared on the circle)."""
        return tuple(isinstance(r, tuple) for r in (self.reads or self.columns))

    def abstraction_of(self, env: gym.Env) -> np.ndarray:
        """The abstraction of `env`'s current state."""
        return np.asarray(env.unwrapped.state, dtype=np.float64)[list(self.columns)]

    def abstraction(self, observations: Any) -> np.ndarray:
        """The start components read back from observations (..., obs_dim)."""
        obs = np.asarray(observations, dtype=np.float64)
        return np.stack([np.arctan2(obs[..., r[1]], obs[..., r[0]]) if isinstance(r, tuple)
                         else obs[..., r] for r in (self.reads or self.columns)], axis=-1)

    @staticmethod
    def observation(env: gym.Env) -> np.ndarray:
        """The env's own observation of its current state."""
        u = env.unwrapped
        for own in ("_get_obs", "_get_ob"):
            if hasattr(u, own):
                return np.asarray(getattr(u, own)(), dtype=np.float32)
        return np.asarray(u.state, dtype=np.float32)

    def reset(
        self, env: gym.Env, start: Any, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        start = check_start(start, self)
        info = _reset_and_set(env, start, self.columns, seed, options)
        return self.observation(env), {**info, "start_state": start}


def classic_adapter(name: str, env: gym.Env | None = None) -> ClassicControlAdapter:
    """The adapter of `name` (a key of `CLASSIC_IDS`), its box read from the env.

    * MountainCar-v0: (position, velocity), the whole state, over the observation box
      ([min_position, max_position] x [-max_speed, max_speed]); root (-0.5, 0), the centre of the
      env's start draw (position uniform in [-0.6, -0.4], velocity 0).
    * Acrobot-v1: the two joint angles over [-pi, pi] (the env wraps them there); the angular
      velocities as the env draws them (uniform in +-0.1); root (0, 0), the hanging pose.
    """
    if name not in CLASSIC_IDS:
        raise ValueError(f"unknown classic-control env {name!r}: choose one of {sorted(CLASSIC_IDS)}")
    own = env is None
    env = env or gym.make(CLASSIC_IDS[name])
    u = env.unwrapped
    if name == "mountaincar":
        adapter = ClassicControlAdapter(CLASSIC_IDS[name], ("position", "velocity"),
                                        (float(u.min_position), -float(u.max_speed)),
                                        (float(u.max_position), float(u.max_speed)),
                                        (-0.5, 0.0), (0, 1))
    else:
        adapter = ClassicControlAdapter(CLASSIC_IDS[name], ("theta1", "theta2"),
                                        (-np.pi, -np.pi), (np.pi, np.pi), (0.0, 0.0), (0, 1),
                                        ((0, 1), (2, 3)))
    if own:
        env.close()
    return adapter


def make_classic(name: str, **kwargs: Any) -> tuple[gym.Env, ClassicControlAdapter]:
    """``gym.make`` of the classic-control task `name` (a key of `CLASSIC_IDS`, the tasks the
    engine trains its DQN on) and its adapter; any other env: `replication.envs.catalog.make_env`."""
    env = gym.make(CLASSIC_IDS[name], **kwargs) if name in CLASSIC_IDS else None
    if env is None:
        raise ValueError(f"unknown classic-control task {name!r} of the engine: choose one of "
                         f"{sorted(CLASSIC_IDS)}, or make any supported gymnasium env with "
                         f"replication.envs.catalog.make_env({name!r}) (e.g. 'Pendulum-v1')")
    return env, classic_adapter(name, env)
