"""Numba kernels (one thread, no fast-math) of the stacked DQN's update: its layers forward and
backward and its loss's gradient for all seeds in one call each, and its optimizer step.

Adam's gradient scaling and update are eleven torch kernels over (rows, P) tensors that do not
fit a core's cache together (grad, m, v and the weights), each streaming them once more; `adam`
does the same arithmetic in one pass (`benchmarks/dqn.py` times the learner). The kernels are
exact, not approximations: every value goes through the same IEEE float32 operations in the same
order as the torch kernels they replace (one rounding per multiply, add, divide or square root;
numba without ``fastmath`` contracts nothing into fused multiply-adds). `tests/test_dqn.py`
checks them bitwise against the torch sequence.

``error_model="numpy"``: a division by zero gives IEEE's inf or nan as torch's does, instead of
numba's Python-style check, which would also keep the loops from vectorizing.

Scalars arrive as ``np.float32``: torch casts a Python scalar to float32 before it multiplies a
float32 tensor, and a Python float would make numba compute in float64.
"""

from __future__ import annotations

import numba
import numpy as np

from replication.matmul import product, transpose

__all__ = ["adam", "layer_forward", "td_gradient", "layer_backward"]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def adam(weights: np.ndarray, grad: np.ndarray, scale: np.ndarray, m: np.ndarray,
         v: np.ndarray, b1: np.float32, c1: np.float32, b2: np.float32, c2: np.float32,
         root_correction: np.float32, eps: np.float32, step_size: np.float32) -> None:
    """In place, one Adam step of row r of `weights` (rows, P) by `grad` scaled by ``scale[r]``
    (its clipping factor), in one pass: ``g = grad * s``, ``m = m * b1 + g * c1``,
    ``v = v * b2 + (g * g) * c2``, ``weights -= (m / (sqrt(v) / root_correction + eps)) *
    step_size`` (torch's ``m.mul_(b1).add_(g * c1)``, ``v.mul_(b2).add_((g * g).mul_(c2))``,
    ``denom = v.sqrt().div_(rc).add_(eps)``, ``w.sub_((m / denom).mul_(step))``). The square
    root is LLVM's ``sqrt`` (the CPU's, correctly rounded as IEEE 754 requires: the bits of
    `replication.matmul.sqrt`)."""
    rows, size = weights.shape
    for r in range(rows):
        s = scale[r]
        for k in range(size):
            g = grad[r, k] * s
            first = m[r, k] * b1 + g * c1
            second = v[r, k] * b2 + (g * g) * c2
            m[r, k], v[r, k] = first, second
            denom = np.sqrt(second) / root_correction + eps
            weights[r, k] = weights[r, k] - (first / denom) * step_size


@numba.njit(cache=True, nogil=True, error_model="numpy")
def layer_forward(x: np.ndarray, flat: np.ndarray, start: int, fan_in: int, fan_out: int,
                  relu: bool, out: np.ndarray) -> None:
    """Row n of `out` (N, B, fan_out) is ``x[n] @ W + b`` of row n's layer that starts at column
    `start` of `flat` (`replication.matmul.flat_layout`: W row-major, then b), then
    torch's ReLU where `relu` (a nan stays nan): `replication.matmul.baddbmm`'s bytes, then
    ``torch.relu_``'s."""
    end = start + fan_in * fan_out
    for n in range(x.shape[0]):
        o, bias = out[n], flat[n, end:end + fan_out]
        product(x[n], flat[n, start:end].reshape((fan_in, fan_out)), o)
        for r in range(o.shape[0]):
            for j in range(fan_out):
                v = o[r, j] + bias[j]
                o[r, j] = np.float32(0) if relu and v < 0 else v


@numba.njit(cache=True, nogil=True, error_model="numpy")
def td_gradient(z: np.ndarray, actions: np.ndarray, y: np.ndarray, mask: np.ndarray,
                grad_z: np.ndarray) -> None:
    """`grad_z` (N, B, A): the gradient by the Q-values `z` of ``sum_n mask_n * mean_b
    smooth_l1(z[n, b, a_nb] - y_nb)`` (beta 1), as torch's kernels compute it: the mask over the
    batch size, ``smooth_l1_loss_backward`` (``-g``, ``g`` or ``x * g``), the gather's
    ``scatter_add_`` onto zeros (``0 + d``, so a -0 becomes +0 as there)."""
    batch = np.float32(z.shape[1])
    for n in range(z.shape[0]):
        g = mask[n] / batch
        for b in range(z.shape[1]):
            a = actions[n, b]
            x = z[n, b, a] - y[n, b]
            d = g if x >= 1 else (-g if x <= -1 else x * g)
            grad_z[n, b, :] = 0
            grad_z[n, b, a] = grad_z[n, b, a] + d


@numba.njit(cache=True, nogil=True, error_model="numpy")
def layer_backward(x: np.ndarray, grad: np.ndarray, flat: np.ndarray, start: int, fan_in: int,
                   fan_out: int, grad_flat: np.ndarray, grad_in: np.ndarray) -> None:
    """For the layer of `layer_forward` with input `x` (N, B, fan_in) and output gradient `grad`
    (N, B, fan_out): row n's weight gradient ``x[n]^T @ grad[n]`` into its place in `grad_flat`
    (N, P), and where `grad_in` has rows, the gradient of the previous ReLU's output,
    ``threshold_backward(grad[n] @ W^T, x[n], 0)`` (zero where ``x <= 0``; a nan passes): the
    products of ``derivatives.yaml``'s formulas as `replication.matmul.bmm` gives them."""
    end = start + fan_in * fan_out
    weights_t = np.empty((fan_out, fan_in), np.float32)
    for n in range(x.shape[0]):
        product(x[n].T, grad[n], grad_flat[n, start:end].reshape((fan_in, fan_out)))
        if grad_in.shape[0] == 0:
            continue
        transpose(flat[n, start:end].reshape((fan_in, fan_out)), weights_t)
        g, xn = grad_in[n], x[n]
        product(grad[n], weights_t, g)
        for r in range(g.shape[0]):
            for i in range(fan_in):
                if xn[r, i] <= 0:
                    g[r, i] = 0
