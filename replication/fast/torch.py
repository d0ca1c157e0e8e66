"""The exact rewrites of torch 2.13.0's autograd backward and Adam step for the stacked DQN: the
same float32 operations in the same order, without autograd's graph or eleven kernels' passes.
`replication.dqn` calls these seams; `tests/test_dqn.py` proves them bitwise against autograd and
torch's Adam arithmetic, `replication.fast.proven` gates them on torch's version.
"""

from __future__ import annotations

import numpy as np
import torch

from replication.fast.kernels import adam, dqn_step, layer_backward, layer_forward, td_gradient
from replication.fast.proven import enabled
from replication.matmul import sqrt

__all__ = ["forward_flat", "gradient", "hand_backward", "adam_update", "fused_step"]

def hand_backward() -> bool:
    """Whether `gradient` replaces autograd (the proven torch is installed, `enabled`)."""
    return enabled("backward")


def forward_flat(flat: torch.Tensor, layout: np.ndarray, x: torch.Tensor) -> list[np.ndarray]:
    """Every layer's input and the output (N, B, actions) of the MLPs whose weights are the rows
    of `flat` (placed as `layout`, `replication.matmul.flat_layout`'s) on inputs `x` (N, B, in),
    one kernel call per layer (`kernels.layer_forward`): the bytes of `replication.dqn.forward`
    layer by layer."""
    f = flat.numpy()
    outputs = [np.ascontiguousarray(x.numpy())]
    for layer, (start, fan_in, fan_out) in enumerate(layout.tolist()):
        out = np.empty((f.shape[0], x.shape[1], fan_out), np.float32)
        layer_forward(outputs[-1], f, start, fan_in, fan_out, layer < len(layout) - 1, out)
        outputs.append(out)
    return outputs


def gradient(flat: torch.Tensor, layout: np.ndarray, b_obs: torch.Tensor, actions: torch.Tensor,
             y: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """The gradient (N, P) of ``sum_n mask_n * mean_b smooth_l1(Q_n(s_nb)[a_nb], y_nb)`` by the
    weights `flat`, the kernels autograd runs for it called directly (``derivatives.yaml``: the
    loss's backward, then per layer ``x^T @ grad``, the bias summed over the batch, ``grad @ W^T``
    and ``threshold_backward``), so the gradient is autograd's bit for bit without its graph
    (`tests/test_dqn.py`). The products and the elementwise steps are one numba call per layer
    (`replication.fast.kernels`); the bias sums stay torch's own reduction."""
    if not flat.dtype == b_obs.dtype == y.dtype == mask.dtype == torch.float32:
        raise ValueError(f"gradient: weights, observations, targets and mask must be float32, "
                         f"got {flat.dtype}, {b_obs.dtype}, {y.dtype}, {mask.dtype}")
    f, layers = flat.numpy(), layout.tolist()
    inputs = forward_flat(flat, layout, b_obs)
    z = inputs.pop()
    grad = np.empty_like(z)
    td_gradient(z, actions.numpy(), y.numpy(), mask.numpy(), grad)
    grad_flat = np.empty_like(f)
    for layer in range(len(layers) - 1, -1, -1):
        start, fan_in, fan_out = layers[layer]
        grad_in = np.empty((f.shape[0], grad.shape[1], fan_in) if layer else (0, 0, 0), np.float32)
        layer_backward(inputs[layer], grad, f, start, fan_in, fan_out, grad_flat, grad_in)
        bias = start + fan_in * fan_out
        grad_flat[:, bias:bias + fan_out] = torch.from_numpy(grad).sum(1).numpy()
        grad = grad_in
    return torch.from_numpy(grad_flat)


def adam_update(flat: torch.Tensor, m: torch.Tensor, v: torch.Tensor, grad: torch.Tensor,
                scale: torch.Tensor | None, b1: float, b2: float, step_size: float,
                root_correction: float, eps: float) -> None:
    """In place, one Adam update of `flat` (rows, P) by ``grad * scale`` with moments `m`, `v`.

    The elementwise work is one numba pass (`replication.fast.kernels.adam`, its square root
    correctly rounded as `replication.matmul.sqrt`'s); it does exactly the operations of the
    torch kernels ``g = grad * scale``, ``m.mul_(b1).add_(g * (1 - b1))``,
    ``v.mul_(b2).add_((g * g).mul_(1 - b2))``, ``denom = sqrt(v).div_(rc).add_(eps)``,
    ``flat.sub_((m / denom).mul_(step))``, which run instead where the rewrite is off.

    Why not ``torch.optim``'s fused or foreach Adam: their kernels contract several operations
    (fused multiply-adds) in the vectorized loop but not in the scalar loop that handles a
    tensor's last few elements, so a seed's result depended on where its rows fell in the
    stacked tensor. Plain multiply, add, sqrt and divide are correctly rounded in both loops.
    """
    if not enabled("adam"):  # the torch kernels the numba pass replicates
        g = grad if scale is None else grad * scale
        m.mul_(b1).add_(g * (1 - b1))
        v.mul_(b2).add_((g * g).mul_(1 - b2))
        denom = sqrt(v).div_(root_correction).add_(eps)
        flat.sub_((m / denom).mul_(step_size))
        return
    f32 = np.float32
    scale = np.ones(len(grad), f32) if scale is None else scale.numpy()[:, 0]
    adam(flat.numpy(), grad.numpy(), scale, m.numpy(), v.numpy(), f32(b1), f32(1 - b1), f32(b2),
         f32(1 - b2), f32(root_correction), f32(eps), f32(step_size))


def fused_step(learner, batch: tuple[torch.Tensor, ...], mask: torch.Tensor) -> bool:
    """`learner`'s update (a `replication.dqn.StackedDQN`) on `batch` as one numba call
    (`replication.fast.kernels.dqn_step`: targets, gradient, clipping and Adam, no torch call
    between them), where both the backward and the Adam rewrite are on; False (nothing done)
    elsewhere, so the learner runs its step by step path."""
    if not (enabled("backward") and enabled("adam")):
        return False
    c, f32 = learner.config, np.float32
    arrays = [np.ascontiguousarray(t.numpy()) for t in batch]
    if not all(a.dtype == np.float32 for i, a in enumerate(arrays) if i != 2) or \
            mask.dtype != torch.float32:
        raise ValueError(f"fused_step: the batch (but its actions) and the mask must be "
                         f"float32, got {[a.dtype for a in arrays]} and {mask.dtype}")
    actions = arrays[2].astype(np.int64)
    if actions.size and not 0 <= actions.min() <= actions.max() < learner.n_actions:
        raise ValueError(f"fused_step: actions must lie in [0, {learner.n_actions}), got "
                         f"{actions.min()} to {actions.max()}")
    step_size, root_correction = learner.adam_scalars()
    dqn_step(learner.flat.numpy(), learner.target_flat.numpy(), learner.adam_m.numpy(),
             learner.adam_v.numpy(), learner._layout, *arrays[:2], actions,
             *arrays[3:], mask.numpy(), f32(c.gamma), bool(c.double_q), f32(c.max_grad_norm),
             f32(0.9), f32(1 - 0.9), f32(0.999), f32(1 - 0.999), f32(root_correction),
             f32(c.adam_eps), f32(step_size))
    return True
