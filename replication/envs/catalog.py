"""Start control for gymnasium envs by id: the adapter every supported env gets
(`adapter_for`, `make_env`), `register_adapter` for an env of your own, and `check_reset`, the
check `StartStateWrapper` runs on every reset.

An adapter follows `replication.envs.adapters.StartStateAdapter`: the abstraction's ``names``,
``low``, ``high`` and ``root`` (the env's own start), ``reset(env, start, seed=, options=)``, and
where it can, ``abstraction(observations)`` (the start read back from an observation), which the
check compares with the start it applied. Supported: every gymnasium classic-control env
(CartPole, Pendulum, MountainCar, MountainCarContinuous, Acrobot) and the MuJoCo envs of
`replication.envs.mujoco.MUJOCO`.
"""

from __future__ import annotations

from typing import Any, Callable

import gymnasium as gym
import numpy as np

from replication.envs.adapters import CartPoleAdapter, ClassicControlAdapter, StartStateAdapter
from replication.envs.mujoco import MUJOCO, mujoco_adapter
from replication.validation import Registry

__all__ = ["register_adapter", "adapter_for", "make_env", "supported", "check_reset",
           "StartMismatch"]

_ADAPTERS = Registry("start-state adapter")


def register_adapter(env_id: str, factory: Callable[[gym.Env], StartStateAdapter]) -> None:
    """Make `env_id` (a gymnasium id) startable: ``factory(made env) -> its adapter``.

    Example:

        >>> import gymnasium as gym
        >>> from replication.envs.adapters import ClassicControlAdapter
        >>> from replication.envs.catalog import adapter_for, register_adapter
        >>> gym.register("MyMountainCar-v0", entry_point="gymnasium.envs.classic_control:MountainCarEnv", max_episode_steps=200)
        >>> register_adapter("MyMountainCar-v0", lambda env: ClassicControlAdapter("MyMountainCar-v0", ("position", "velocity"), (-1.2, -0.07), (0.6, 0.07), (-0.5, 0.0), (0, 1)))
        >>> adapter_for("MyMountainCar-v0").names
        ('position', 'velocity')
    """
    _ADAPTERS.add(env_id, factory)


def supported() -> tuple[str, ...]:
    """Every gymnasium id with a registered adapter.

    Example:

        >>> from replication.envs.catalog import supported
        >>> "Pendulum-v1" in supported() and "Hopper-v5" in supported()
        True
    """
    return _ADAPTERS.names()


def adapter_for(env: gym.Env | str) -> StartStateAdapter:
    """The adapter of `env` (a made env, read from its spec; or a gymnasium id, made for it).

    Example:

        >>> from replication.envs.catalog import adapter_for
        >>> adapter = adapter_for("Pendulum-v1")
        >>> adapter.names, adapter.low, adapter.high
        (('theta', 'theta_dot'), array([-3.14159265, -8.        ]), array([3.14159265, 8.        ]))
    """
    own = isinstance(env, str)
    made = gym.make(env) if own else env
    env_id = made.spec.id if made.spec is not None else None
    if env_id not in _ADAPTERS:
        if own:
            made.close()
        raise ValueError(f"no start-state adapter for {env_id!r}: supported are {supported()}; "
                         "register one with replication.envs.catalog.register_adapter(env_id, "
                         "factory)")
    adapter = _ADAPTERS[env_id](made)
    if own:
        made.close()
    return adapter


def make_env(env_id: str, **kwargs: Any) -> tuple[gym.Env, StartStateAdapter]:
    """``gym.make(env_id, **kwargs)`` and its adapter.

    Example:

        >>> from replication.envs.catalog import make_env
        >>> env, adapter = make_env("InvertedPendulum-v5")  # MuJoCo, through set_state(qpos, qvel)
        >>> obs, info = adapter.reset(env, [0.5, 0.1], seed=0)
        >>> adapter.abstraction(obs).round(6)
        array([0.5, 0.1])
    """
    if env_id not in _ADAPTERS:
        raise ValueError(f"no start-state adapter for {env_id!r}: supported are {supported()}")
    env = gym.make(env_id, **kwargs)
    return env, adapter_for(env)


class StartMismatch(ValueError):
    """A reset's observation that is not what the adapter says it applied.

    Example:

        >>> from replication.envs.catalog import StartMismatch
        >>> issubclass(StartMismatch, ValueError)
        True
    """


def check_reset(env: gym.Env, adapter: Any, observation: Any, start: np.ndarray) -> None:
    """Refuse, naming the env and the mismatch, an observation outside the env's observation
    space, or one whose abstraction (`adapter.abstraction`, where the adapter has one) is not the
    start applied (angles compared on the circle, to float32's precision).

    Example:

        >>> from replication.envs.catalog import StartMismatch, check_reset, make_env
        >>> env, adapter = make_env("MountainCar-v0")
        >>> obs, info = adapter.reset(env, [-0.9, 0.01], seed=0)
        >>> check_reset(env, adapter, obs, info["start_state"])  # silent: the start is what it shows
        >>> try:
        ...     check_reset(env, adapter, obs, [0.3, 0.0])
        ... except StartMismatch as err:
        ...     print(str(err)[:58])
        MountainCar-v0: the observation after reset shows position
    """
    name = env.spec.id if env.spec is not None else type(env.unwrapped).__name__
    space = env.observation_space
    obs = np.asarray(observation)
    if not space.contains(observation):
        raise StartMismatch(
            f"{name}: the observation after reset (shape {obs.shape}, dtype {obs.dtype}) is not "
            f"in the env's observation space {space}: {type(adapter).__name__} returned "
            "something else than the env's own observation")
    if not hasattr(adapter, "abstraction"):
        return
    read = np.asarray(adapter.abstraction(obs), dtype=np.float64)
    gap = read - np.asarray(start, dtype=np.float64)
    periodic = np.asarray(getattr(adapter, "periodic", (False,) * len(gap)))
    gap = np.where(periodic, (gap + np.pi) % (2 * np.pi) - np.pi, gap)
    tolerance = 1e-5 * np.maximum(1.0, np.abs(np.asarray(start, dtype=np.float64)))
    if not np.all(np.abs(gap) <= tolerance):
        worst = int(np.argmax(np.abs(gap) / tolerance))
        raise StartMismatch(
            f"{name}: the observation after reset shows {adapter.names[worst]}={read[worst]!r}, "
            f"not the start applied, {start[worst]!r}: the adapter did not put the env where it "
            "says")


def _classic(env_id: str, names: tuple[str, ...], low: Callable, high: Callable,
             root: tuple[float, ...], columns: tuple[int, ...],
             reads: tuple[Any, ...]) -> Callable[[gym.Env], ClassicControlAdapter]:
    def factory(env: gym.Env) -> ClassicControlAdapter:
        u = env.unwrapped
        return ClassicControlAdapter(env_id, names, low(u), high(u), root, columns, reads)
    return factory


register_adapter("CartPole-v1", CartPoleAdapter.from_env)
register_adapter("MountainCar-v0", _classic(
    "MountainCar-v0", ("position", "velocity"),
    lambda u: (float(u.min_position), -float(u.max_speed)),
    lambda u: (float(u.max_position), float(u.max_speed)), (-0.5, 0.0), (0, 1), (0, 1)))
register_adapter("MountainCarContinuous-v0", _classic(
    "MountainCarContinuous-v0", ("position", "velocity"),
    lambda u: (float(u.min_position), -float(u.max_speed)),
    lambda u: (float(u.max_position), float(u.max_speed)), (-0.5, 0.0), (0, 1), (0, 1)))
register_adapter("Acrobot-v1", _classic(
    "Acrobot-v1", ("theta1", "theta2"), lambda u: (-np.pi, -np.pi), lambda u: (np.pi, np.pi),
    (0.0, 0.0), (0, 1), ((0, 1), (2, 3))))
register_adapter("Pendulum-v1", _classic(
    "Pendulum-v1", ("theta", "theta_dot"), lambda u: (-np.pi, -float(u.max_speed)),
    lambda u: (np.pi, float(u.max_speed)), (0.0, 0.0), (0, 1), ((0, 1), 2)))
for _id in MUJOCO:
    register_adapter(_id, mujoco_adapter)
