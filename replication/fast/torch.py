"""The seam between the stacked DQN and torch 2.13.0: its whole update as one numba call
(`fused_step`, `replication.fast.kernels.dqn_step`: the same float32 operations in the same order
as autograd's backward and torch's Adam kernels, without autograd's graph or a torch call between
them), and its forward layer by layer (`forward_flat`). `tests/test_dqn.py` proves the update
bitwise against autograd and torch's Adam arithmetic; `replication.fast.proven` gates it on
torch's version.
"""

from __future__ import annotations

import numpy as np
import torch

from replication.fast.kernels import dqn_step, layer_forward
from replication.fast.proven import enabled

__all__ = ["forward_flat", "fused_step"]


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
    b1, b2 = learner.ADAM_BETAS
    step_size, root_correction = learner.adam_scalars()
    dqn_step(learner.flat.numpy(), learner.target_flat.numpy(), learner.adam_m.numpy(),
             learner.adam_v.numpy(), learner._layout, *arrays[:2], actions,
             *arrays[3:], mask.numpy(), f32(c.gamma), bool(c.double_q), f32(c.max_grad_norm),
             f32(b1), f32(1 - b1), f32(b2), f32(1 - b2), f32(root_correction),
             f32(c.adam_eps), f32(step_size))
    return True
