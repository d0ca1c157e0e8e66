"""Numba kernels (one thread, no fast-math) of the stacked DQN's optimizer step.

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

__all__ = ["adam_moments", "adam_step"]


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
