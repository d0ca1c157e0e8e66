"""Numba kernels (one thread, no fast-math) of the stacked DQN: its whole update for all seeds in
one call (`dqn_step`: the TD targets, the loss's gradient layer by layer, clipping, Adam), its
replay reads, acting and storing.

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

from replication.fast.reductions import column_sums, row_square_sums
from replication.matmul import product, transpose

__all__ = ["adam", "layer_forward", "td_gradient", "layer_backward", "epsilon_greedy",
           "replay_rows", "dqn_step", "store_transitions"]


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
            for k in range(grad_z.shape[2]):
                grad_z[n, b, k] = 0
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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _first_max(q: np.ndarray, row: int) -> int:
    """The index of the first largest of ``q[row]``, a nan counting as largest (torch's
    ``max`` and ``argmax`` along a dim: a later equal value never replaces an earlier one)."""
    best = 0
    for a in range(1, q.shape[1]):
        if np.isnan(q[row, best]):
            break
        if np.isnan(q[row, a]) or q[row, a] > q[row, best]:
            best = a
    return best


@numba.njit(cache=True, nogil=True, error_model="numpy")
def epsilon_greedy(q: np.ndarray, slots: np.ndarray, u: np.ndarray, epsilon: float,
                   n_actions: int, active: np.ndarray, actions: np.ndarray) -> None:
    """`actions` (seeds,) of `replication.dqn.StackedDQN.act`: seed i takes the random action
    ``int(u[i, 1] * n_actions)`` where ``u[i, 0] < epsilon``, else its greedy one, the first
    largest of its Q-values (row j of `q` is seed ``slots[j]``'s; a nan counts as largest, as
    in torch's ``argmax``; 0 for a seed without a row); 0 where inactive."""
    for i in range(actions.shape[0]):
        actions[i] = 0
    for j in range(slots.shape[0]):
        actions[slots[j]] = _first_max(q, j)
    for i in range(actions.shape[0]):
        if u[i, 0] < epsilon:
            actions[i] = np.int64(u[i, 1] * n_actions)
        if not active[i]:
            actions[i] = 0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def replay_rows(buffer: np.ndarray, rows: np.ndarray, u: np.ndarray, size: int, obs_dim: int):
    """Each slot's replay batch from `buffer` (seeds, capacity, 2 d + 3): slot s draws the
    transitions ``int(u[s, b] * size)`` of buffer row ``rows[s]`` (`u` float64 uniforms, the
    product in float64 and truncated, as numpy's ``(u * size).astype(int64)``). Returns
    contiguous (obs, next_obs, action, reward, terminated), actions truncated to int64 as
    torch's ``.long()``."""
    slots, batch, d = u.shape[0], u.shape[1], obs_dim
    obs = np.empty((slots, batch, d), np.float32)
    nxt = np.empty((slots, batch, d), np.float32)
    act = np.empty((slots, batch), np.int64)
    rew, term = np.empty((slots, batch), np.float32), np.empty((slots, batch), np.float32)
    for s in range(slots):
        for b in range(batch):
            r, i = rows[s], np.int64(u[s, b] * size)
            for k in range(d):
                obs[s, b, k], nxt[s, b, k] = buffer[r, i, k], buffer[r, i, d + k]
            act[s, b] = np.int64(buffer[r, i, 2 * d])
            rew[s, b], term[s, b] = buffer[r, i, 2 * d + 1], buffer[r, i, 2 * d + 2]
    return obs, nxt, act, rew, term


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _forward(flat: np.ndarray, layout: np.ndarray, x: np.ndarray):
    """Every layer's input and the output of the MLPs in the rows of `flat` on `x` (N, B, in):
    `replication.fast.torch.forward_flat` inside numba."""
    outputs = [x]
    last = layout.shape[0] - 1
    for layer in range(layout.shape[0]):
        start, fan_in, fan_out = layout[layer, 0], layout[layer, 1], layout[layer, 2]
        out = np.empty((flat.shape[0], x.shape[1], fan_out), np.float32)
        layer_forward(outputs[-1], flat, start, fan_in, fan_out, layer < last, out)
        outputs.append(out)
    return outputs


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _td_targets(flat, target, layout, nxt, rew, term, gamma, double_q):
    """``r + gamma (1 - terminated) Q_target(s', a')`` (float32, in torch's order: ``gamma *
    (1 - term)``, times the value, plus the reward), a' the target's argmax or, with
    `double_q`, the online network's: `replication.dqn.StackedDQN.targets`."""
    q_target = _forward(target, layout, nxt)[-1]
    choice = _forward(flat, layout, nxt)[-1] if double_q else q_target
    y = np.empty(rew.shape, np.float32)
    for s in range(rew.shape[0]):
        for b in range(rew.shape[1]):
            value = q_target[s, b, _first_max(choice[s], b)]
            y[s, b] = rew[s, b] + (gamma * (np.float32(1) - term[s, b])) * value
    return y


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _gradient(flat, layout, obs, act, y, mask):
    """The gradient (N, P) of ``sum_n mask_n * mean_b smooth_l1(Q_n(s_nb)[a_nb], y_nb)`` by the
    weights `flat`, the kernels autograd runs for it (``derivatives.yaml``: the loss's backward,
    then per layer ``x^T @ grad``, the bias summed over the batch as torch sums it
    (`column_sums`), ``grad @ W^T`` and ``threshold_backward``)."""
    inputs = _forward(flat, layout, obs)
    z = inputs.pop()
    grad = np.empty_like(z)
    td_gradient(z, act, y, mask, grad)
    grad_flat = np.empty_like(flat)
    for layer in range(layout.shape[0] - 1, -1, -1):
        start, fan_in, fan_out = layout[layer, 0], layout[layer, 1], layout[layer, 2]
        shape = (flat.shape[0], grad.shape[1], fan_in) if layer else (0, 0, 0)
        grad_in = np.empty(shape, np.float32)
        layer_backward(inputs[layer], grad, flat, start, fan_in, fan_out, grad_flat, grad_in)
        bias = start + fan_in * fan_out
        column_sums(grad, grad_flat[:, bias:bias + fan_out])
        grad = grad_in
    return grad_flat


@numba.njit(cache=True, nogil=True, error_model="numpy")
def dqn_step(flat, target, m, v, layout, obs, nxt, act, rew, term, mask, gamma, double_q,
             max_norm, b1, c1, b2, c2, root_correction, eps, step_size) -> None:
    """One update of every row of `flat` on its batch, in place: the TD targets, the loss's
    gradient, per-row clipping to `max_norm` (torch's ``clamp(max_norm * reciprocal(sqrt(
    (g * g).sum()) + 1e-6), max=1)``) and `adam`: `replication.dqn.StackedDQN.update`'s
    torch calls and kernels, the same operations in the same order, in one call."""
    y = _td_targets(flat, target, layout, nxt, rew, term, gamma, double_q)
    grad = _gradient(flat, layout, obs, act, y, mask)
    squares = np.empty(flat.shape[0], np.float32)
    row_square_sums(grad, squares)
    scale = np.empty(flat.shape[0], np.float32)
    for r in range(flat.shape[0]):
        s = (np.float32(1) / (np.sqrt(squares[r]) + np.float32(1e-6))) * max_norm
        scale[r] = np.float32(1) if s > 1 else s
    adam(flat, grad, scale, m, v, b1, c1, b2, c2, root_correction, eps, step_size)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def store_transitions(buffer: np.ndarray, position: int, obs: np.ndarray, next_obs: np.ndarray,
                      actions: np.ndarray, rewards: np.ndarray, terminated: np.ndarray) -> None:
    """``buffer[i, position] = [obs[i], next_obs[i], actions[i], rewards[i], terminated[i]]``
    for every seed i, each value rounded once to float32 (as numpy's concatenation to float64,
    then torch's cast, rounds it: the float32 and integer values are exact in float64)."""
    d = obs.shape[1]
    for i in range(buffer.shape[0]):
        for k in range(d):
            buffer[i, position, k] = np.float32(obs[i, k])
            buffer[i, position, d + k] = np.float32(next_obs[i, k])
        buffer[i, position, 2 * d] = np.float32(actions[i])
        buffer[i, position, 2 * d + 1] = np.float32(rewards[i])
        buffer[i, position, 2 * d + 2] = np.float32(1) if terminated[i] else np.float32(0)
