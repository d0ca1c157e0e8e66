"""The exact rewrite of gymnasium 1.4.0's ``CartPoleVectorEnv.step``: its float64 arithmetic in
its order, in one numba loop (one thread, no fast-math), for `replication.envs.tasks` and the
greedy evaluation. `tests/test_envs.py` proves it bitwise against gymnasium's own step."""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from replication.fast.proven import enabled

__all__ = ["cartpole_vector_step", "cartpole_euler"]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def cartpole_euler(state: np.ndarray, action: np.ndarray, costheta: np.ndarray,
                   sintheta: np.ndarray, steps: np.ndarray, terminated: np.ndarray,
                   constants: np.ndarray) -> None:
    """In place, one Euler step of every CartPole of `state` (4, n) under `action` (n,), given
    ``cos`` and ``sin`` of its angle (numpy's: its vectorized sine may round otherwise than
    libm's), with gymnasium's ``CartPoleVectorEnv.step`` arithmetic in its order: `constants`
    holds gravity, masspole, total_mass, length, polemass_length, force_mag, tau, x_threshold,
    theta_threshold_radians. Counts the step in `steps` (int32) and writes `terminated`."""
    gravity, masspole, total_mass, length = constants[0], constants[1], constants[2], constants[3]
    polemass_length, force_mag, tau = constants[4], constants[5], constants[6]
    x_threshold, theta_threshold = constants[7], constants[8]
    for i in range(state.shape[1]):
        x, x_dot, theta, theta_dot = state[0, i], state[1, i], state[2, i], state[3, i]
        force = np.sign(action[i] - 0.5) * force_mag
        c, s = costheta[i], sintheta[i]
        temp = (force + polemass_length * (theta_dot * theta_dot) * s) / total_mass
        thetaacc = (gravity * s - c * temp) / (
            length * (4.0 / 3.0 - masspole * (c * c) / total_mass))
        xacc = temp - polemass_length * thetaacc * c / total_mass
        x = x + tau * x_dot
        x_dot = x_dot + tau * xacc
        theta = theta + tau * theta_dot
        theta_dot = theta_dot + tau * thetaacc
        state[0, i], state[1, i], state[2, i], state[3, i] = x, x_dot, theta, theta_dot
        terminated[i] = (x < -x_threshold or x > x_threshold or theta < -theta_threshold
                         or theta > theta_threshold)
        steps[i] += 1


def cartpole_vector_step(env: Any, action: np.ndarray) -> tuple:
    """``env.step(action)`` of gymnasium's `CartPoleVectorEnv` `env` (Euler integrator, default
    reward), returning and leaving behind the same arrays bit for bit in fewer numpy calls
    (gymnasium's step makes some thirty on arrays of n); gymnasium's own step where
    this rewrite is off (`replication.fast.proven`).

    The physics is gymnasium's, replayed: the same float64 operations in the same order in one
    numba loop (`cartpole_euler`), with numpy's cosine and sine, then
    gymnasium's NEXT_STEP auto-reset of the envs done at the previous step (drawn from the env's
    own generator, as it draws them). Where gymnasium spent its time: about 30 numpy calls on
    arrays of n and an ``action_space.contains`` check per step. Tested bitwise against
    ``env.step`` (`tests/test_envs.py`)."""
    if not enabled("cartpole_step"):
        return env.step(action)
    if env.kinematics_integrator != "euler" or env._sutton_barto_reward:
        raise ValueError("cartpole_vector_step replays the Euler integrator and default reward")
    action = np.asarray(action)
    if action.shape != (env.num_envs,) or not ((action == 0) | (action == 1)).all():
        raise ValueError(f"CartPole actions must be {env.num_envs} zeros and ones, got {action!r}")
    state, n = env.state, env.num_envs
    terminated = np.empty(n, dtype=bool)
    constants = np.array([env.gravity, env.masspole, env.total_mass, env.length,
                          env.polemass_length, env.force_mag, env.tau, env.x_threshold,
                          env.theta_threshold_radians])
    cartpole_euler(state, action.astype(np.int64), np.cos(state[2]), np.sin(state[2]),
                   env.steps, terminated, constants)
    truncated = env.steps >= env.max_episode_steps
    reward = np.ones(n, dtype=np.float32)
    done = env.prev_done
    if done.any():
        state[:, done] = env.np_random.uniform(low=env.low, high=env.high, size=(4, done.sum()))
        env.steps[done] = 0
        reward[done], terminated[done], truncated[done] = 0.0, False, False
    env.prev_done = np.logical_or(terminated, truncated)
    return state.T.astype(np.float32), reward, terminated, truncated, {}
