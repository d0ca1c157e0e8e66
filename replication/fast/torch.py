"""The exact rewrites of torch 2.13.0's autograd backward and Adam step for the stacked DQN: the
same float32 operations in the same order, without autograd's graph or eleven kernels' passes.
`replication.dqn` calls these seams; `tests/test_dqn.py` proves them bitwise against autograd and
torch's Adam arithmetic, `replication.fast.proven` gates them on torch's version.
"""

from __future__ import annotations

import numpy as np
import torch

from replication.fast.kernels import adam_moments, adam_step
from replication.fast.proven import enabled
from replication.matmul import bmm, sqrt

__all__ = ["backward", "hand_backward", "adam_update"]

Params = list[torch.Tensor]


def hand_backward() -> bool:
    """Whether `backward` replaces autograd (the proven torch is installed, `enabled`)."""
    return enabled("backward")


def backward(params: Params, inputs: list[torch.Tensor], grad: torch.Tensor) -> Params:
    """The gradients of every layer tensor of `params` given the gradient (N, B, actions) of the
    output of `forward_saved` and its saved `inputs`: the kernels autograd runs for a linear layer
    and ``relu`` (``derivatives.yaml``: ``grad @ W^T``, ``x^T @ grad``, the bias summed over the
    batch, ``threshold_backward`` on the ReLU output; the products are `replication.matmul`'s, as
    `_Linear` gives them to autograd), called directly, so the gradients are autograd's bit for
    bit without building its graph (`tests/test_dqn.py`)."""
    grads: Params = [torch.empty(0)] * len(params)
    for j in range(len(params) - 2, -1, -2):
        x = inputs[j // 2]
        grads[j] = bmm(x.transpose(1, 2), grad)
        grads[j + 1] = grad.sum(1, keepdim=True)
        if j:
            grad = torch.ops.aten.threshold_backward(bmm(grad, params[j].transpose(1, 2)), x, 0)
    return grads


def adam_update(flat: torch.Tensor, m: torch.Tensor, v: torch.Tensor, grad: torch.Tensor,
                scale: torch.Tensor | None, b1: float, b2: float, step_size: float,
                root_correction: float, eps: float) -> None:
    """In place, one Adam update of `flat` (rows, P) by ``grad * scale`` with moments `m`, `v`.

    The elementwise work is two fused numba passes (`replication.fast.kernels`) around the
    square root (`replication.matmul.sqrt`, correctly rounded); they do exactly the operations of
    the torch kernels ``g = grad * scale``, ``m.mul_(b1).add_(g * (1 - b1))``,
    ``v.mul_(b2).add_((g * g).mul_(1 - b2))``, ``denom = sqrt(v).div_(rc).add_(eps)``,
    ``flat.sub_((m / denom).mul_(step))``, which run instead where the rewrite is off.

    Why not ``torch.optim``'s fused or foreach Adam: their kernels contract several operations
    (fused multiply-adds) in the vectorized loop but not in the scalar loop that handles a
    tensor's last few elements, so a seed's result depended on where its rows fell in the
    stacked tensor. Plain multiply, add, sqrt and divide are correctly rounded in both loops.
    """
    if not enabled("adam"):  # the torch kernels the numba passes replicate
        g = grad if scale is None else grad * scale
        m.mul_(b1).add_(g * (1 - b1))
        v.mul_(b2).add_((g * g).mul_(1 - b2))
        denom = sqrt(v).div_(root_correction).add_(eps)
        flat.sub_((m / denom).mul_(step_size))
        return
    f32 = np.float32
    scale = np.ones(len(grad), f32) if scale is None else scale.numpy()[:, 0]
    m_, v_, v_nonzero = m.numpy(), v.numpy(), torch.empty_like(v)
    adam_moments(grad.numpy(), scale, m_, v_, v_nonzero.numpy(), f32(b1), f32(1 - b1), f32(b2),
                 f32(1 - b2))
    adam_step(flat.numpy(), m_, v_, sqrt(v_nonzero).numpy(), f32(root_correction), f32(eps),
              f32(step_size))
