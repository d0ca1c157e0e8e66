"""Numba kernels (one thread, no fast-math): the stacked DQN's optimizer step, and CartPole's
vector step (`cartpole_euler`, for `replication.envs.tasks.cartpole_vector_step`).

Adam's gradient scaling and update are eleven torch kernels over (rows, P) tensors that do not
fit a core's cache together (grad, m, v and the weights), each streaming them once more; these
two loops do the same arithmetic in two passes (`benchmarks/dqn.py` times the learner). They are
exact, not approximations: every value goes through the same IEEE float32
operations in the same order as the torch kernels they replace (one rounding per multiply, add or
divide; numba without ``fastmath`` contracts nothing into fused multiply-adds), and the square root
is `replication.matmul.sqrt`, correctly rounded. `tests/test_dqn.py` checks them bitwise against the torch sequence.

``error_model="numpy"``: a division by zero gives IEEE's inf or nan as torch's does, instead of
numba's Python-style check, which would also keep the loops from vectorizing.

Scalars arrive as ``np.float32``: torch casts a Python scalar to float32 before it multiplies a
float32 tensor, and a Python float would make numba compute in float64.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["adam_moments", "adam_step", "cartpole_euler"]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def adam_moments(grad: np.ndarray, scale: np.ndarray, m: np.ndarray, v: np.ndarray,
                 v_nonzero: np.ndarray, b1: np.float32, c1: np.float32, b2: np.float32,
                 c2: np.float32) -> None:
    """In place, row r of `grad` (rows, P) scaled by ``scale[r]`` (its clipping factor), then
    ``m = m * b1 + g * c1`` and ``v = v * b2 + (g * g) * c2`` (torch's
    ``m.mul_(b1).add_(g * c1)``, ``v.mul_(b2).add_((g * g).mul_(c2))``).

    `v_nonzero` receives v with its zeros replaced by 1, for the square root
    (`replication.matmul.sqrt`), and `adam_step` puts the root of those zeros back as 0: the
    same values as the root of v itself, and a DQN's second moments hold many zeros (weights of
    units that never fire)."""
    rows, size = grad.shape
    for r in range(rows):
        s = scale[r]
        for k in range(size):
            g = grad[r, k] * s
            m[r, k] = m[r, k] * b1 + g * c1
            second = v[r, k] * b2 + (g * g) * c2
            v[r, k] = second
            v_nonzero[r, k] = second if second != 0 else np.float32(1)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def adam_step(weights: np.ndarray, m: np.ndarray, v: np.ndarray, root_v: np.ndarray,
              root_correction: np.float32, eps: np.float32, step_size: np.float32) -> None:
    """In place, ``weights -= (m / (sqrt(v) / root_correction + eps)) * step_size`` elementwise
    (torch's ``denom = v.sqrt().div_(rc).add_(eps)``, ``w.sub_((m / denom).mul_(step))``), given
    ``root_v``, the square root of `adam_moments`' ``v_nonzero``."""
    rows, size = weights.shape
    for r in range(rows):
        for k in range(size):
            root = root_v[r, k] if v[r, k] != 0 else np.float32(0)
            denom = root / root_correction + eps
            weights[r, k] = weights[r, k] - (m[r, k] / denom) * step_size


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
