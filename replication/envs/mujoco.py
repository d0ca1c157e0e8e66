"""Start states for gymnasium's MuJoCo envs: some joint positions set through the env's own
``set_state(qpos, qvel)``, every other coordinate as the env drew it at reset.

The abstraction the RRT grows in is declared per env (`MUJOCO`): the coordinates that decide
whether an episode survives (a pole's angle, a torso's height and pitch), in a box inside the
env's healthy range. Physics, rewards and termination stay gymnasium's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from replication.envs.adapters import check_start

__all__ = ["MujocoAdapter", "MUJOCO", "mujoco_adapter"]


@dataclass(frozen=True)
class MujocoAdapter:
    """A MuJoCo env's start: components `qpos` of the joint positions set to the start after
    the env's own reset (its noise on the rest of ``qpos`` and on ``qvel`` kept), the
    observation the env's own ``_get_obs`` of that state."""

    env_id: str
    names: tuple[str, ...]
    box_low: tuple[float, ...]
    box_high: tuple[float, ...]
    start_root: tuple[float, ...]
    qpos: tuple[int, ...]
    """The ``qpos`` indices the start sets, in the order of `names`."""
    offset: int = 0
    """How many leading ``qpos`` entries the observation leaves out (the x position of a
    walker, unless the env keeps it): ``qpos[i]`` is observation component ``i - offset``."""

    @property
    def low(self) -> np.ndarray:
        return np.array(self.box_low, dtype=np.float64)

    @property
    def high(self) -> np.ndarray:
        return np.array(self.box_high, dtype=np.float64)

    @property
    def root(self) -> np.ndarray:
        """The env's own start in the abstraction (its ``init_qpos`` there)."""
        return np.array(self.start_root, dtype=np.float64)

    def abstraction(self, observations: Any) -> np.ndarray:
        """The abstraction of observations (..., obs_dim): where they show the set joints."""
        columns = [i - self.offset for i in self.qpos]
        return np.asarray(observations)[..., columns].astype(np.float64)

    def reset(self, env: gym.Env, start: Any, *, seed: int | None = None,
              options: dict | None = None) -> tuple[np.ndarray, dict]:
        start = check_start(start, self)
        _, info = env.reset(seed=seed, options=options)
        u = env.unwrapped
        qpos, qvel = np.array(u.data.qpos, dtype=np.float64), np.array(u.data.qvel)
        qpos[list(self.qpos)] = start
        u.set_state(qpos, qvel)
        return u._get_obs(), {**info, "start_state": start}


MUJOCO = {
    "InvertedPendulum-v5": (("slider", "hinge"), (-1.0, -0.2), (1.0, 0.2), (0, 1)),
    "Hopper-v5": (("torso_z", "torso_angle"), (0.9, -0.2), (1.5, 0.2), (1, 2)),
    "HalfCheetah-v5": (("torso_z", "torso_pitch"), (-0.2, -0.5), (0.4, 0.5), (1, 2)),
    "Walker2d-v5": (("torso_z", "torso_angle"), (0.9, -0.5), (1.6, 0.5), (1, 2)),
}
"""gym id -> (names, box low, box high, qpos indices) of the abstraction: InvertedPendulum's cart
position over its rail and pole angle within its termination bound (|angle| <= 0.2); the
walkers' torso height and pitch inside their healthy range (Hopper: z > 0.7, |angle| < 0.2;
Walker2d: 0.8 < z < 2, |angle| < 1), HalfCheetah's (which never terminates) around its rest
pose."""


def mujoco_adapter(env: gym.Env) -> MujocoAdapter:
    """The adapter of a made MuJoCo env of `MUJOCO`, its root the env's ``init_qpos``."""
    env_id = env.spec.id if env.spec is not None else None
    if env_id not in MUJOCO:
        raise ValueError(f"no start-state abstraction is declared for MuJoCo env {env_id!r}: "
                         f"choose one of {sorted(MUJOCO)} or register your own adapter "
                         "(replication.envs.catalog.register_adapter)")
    names, low, high, qpos = MUJOCO[env_id]
    u = env.unwrapped
    offset = 1 if getattr(u, "_exclude_current_positions_from_observation", False) else 0
    root = tuple(float(u.init_qpos[i]) for i in qpos)
    return MujocoAdapter(env_id, names, low, high, root, qpos, offset)
