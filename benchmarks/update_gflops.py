"""How far the DQN update is from the core's limit: ``python benchmarks/update_gflops.py
[--seeds 50] [--updates 300]``.

Times `StackedDQN.update` (one gradient step of every seed on its own replay batch: the online
and target forwards, the loss, the backward, clipping, Adam) at the default CartPole DQN, and
divides the matrix products' floating-point operations by it: the update's achieved GFLOP/s;
then the same products alone and the replay batch's drawing alone, so the update splits into
its products, its replay reads and the rest.
Beside it, on the same core in the same run: our portable product (`replication.matmul`, no
fused multiply-add, a fixed summation order) on the update's largest shape, torch's own ``bmm``
(MKL) on that shape, and MKL's single-thread ``sgemm`` on 1024 x 1024 matrices, the core's
practical peak for a float32 product (with fused multiply-adds, which the portable products may
not use: their own ceiling is about half of it). One torch thread; each time the fastest of 5
rounds.
"""

from __future__ import annotations

import argparse
import os
import time

import replication  # noqa: F401  (first: the pinned code paths)
import numpy as np
import torch

from replication.dqn import DQNConfig, StackedDQN
from replication.experiment.provenance import run_header
from replication.matmul import baddbmm, bmm



def _seconds(fn, repeats: int, rounds: int = 5) -> float:
    """Seconds per call, the fastest of `rounds` rounds of `repeats` calls (as ``timeit``
    advises: the slower rounds measure the machine's other work, not the code)."""
    fn()
    best = float("inf")
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(repeats):
            fn()
        best = min(best, (time.perf_counter() - start) / repeats)
    return best


def product_flops(sizes: list[int], batch: int, double_q: bool) -> int:
    """Multiply-adds x 2 of one seed's update: the online forward, the target forward (and the
    online one on next states for Double DQN), the backward's input gradients (every layer but
    the first) and its weight gradients."""
    layer = sum(a * b for a, b in zip(sizes[:-1], sizes[1:]))
    inputs = sum(a * b for a, b in zip(sizes[1:-1], sizes[2:]))
    return 2 * batch * (layer * (3 if double_q else 2) + inputs + layer)


def filled_learner(seeds: int, config: DQNConfig) -> StackedDQN:
    """A learner whose replay buffers are full of random transitions (valid actions, none
    terminal), as they are from step ``buffer_size`` on."""
    dqn = StackedDQN(list(range(seeds)), 4, 2, config)
    rng = np.random.default_rng(0)
    dqn.buffer.copy_(torch.as_tensor(rng.standard_normal(dqn.buffer.shape), dtype=torch.float32))
    dqn.buffer[..., 8] = torch.as_tensor(rng.integers(0, 2, dqn.buffer.shape[:2]),
                                         dtype=torch.float32)  # actions
    dqn.buffer[..., 10] = 0.0  # not terminal
    dqn.t = config.buffer_size
    return dqn


def update_seconds(dqn: StackedDQN, updates: int) -> tuple[float, float]:
    """Seconds of one `StackedDQN.update` on a fresh replay batch, and of drawing that batch
    alone (random rows of every seed's full buffer: memory reads more than arithmetic)."""
    mask = torch.ones(dqn.n)
    update = _seconds(lambda: dqn.update(dqn._replay_batch(), mask), updates)
    return update, _seconds(dqn._replay_batch, updates)


def products_seconds(seeds: int, sizes: list[int], batch: int, double_q: bool) -> float:
    """Seconds of the update's matrix products alone, on the same shapes as `StackedDQN.update`
    (forwards with their biases, then the backward's products of transposed views), each one
    `replication.matmul` call over all seeds, without anything between them."""
    layers = [(torch.randn(seeds, a, b), torch.randn(seeds, 1, b))
              for a, b in zip(sizes[:-1], sizes[1:])]
    inputs = [torch.randn(seeds, batch, a) for a in sizes[:-1]]
    grads = [torch.randn(seeds, batch, b) for b in sizes[1:]]

    def products() -> None:
        for _ in range(3 if double_q else 2):  # online (saved), target (and online on s')
            for (w, bias), x in zip(layers, inputs):
                baddbmm(bias, x, w)
        for j in range(len(layers) - 1, -1, -1):
            bmm(inputs[j].transpose(1, 2), grads[j])
            if j:
                bmm(grads[j], layers[j][0].transpose(1, 2))

    return _seconds(products, 100)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--updates", type=int, default=300)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(run_header(f"python benchmarks/update_gflops.py --seeds {args.seeds}"))
    config = DQNConfig()
    sizes = [4, *config.hidden, 2]
    dqn = filled_learner(args.seeds, config)
    update, replay = update_seconds(dqn, args.updates)
    buffer_mb = dqn.buffer.numel() * dqn.buffer.element_size() / 1e6
    products = products_seconds(args.seeds, sizes, config.batch_size, config.double_q)
    flops = args.seeds * product_flops(sizes, config.batch_size, config.double_q)
    h = config.hidden[0]
    a, b = torch.randn(args.seeds, config.batch_size, h), torch.randn(args.seeds, h, h)
    shape_flops = 2 * args.seeds * config.batch_size * h * h
    ours = _seconds(lambda: bmm(a, b), 200)
    mkl = _seconds(lambda: torch.bmm(a, b), 200)
    big_a, big_b = torch.randn(1024, 1024), torch.randn(1024, 1024)
    peak = 2 * 1024 ** 3 / _seconds(lambda: torch.mm(big_a, big_b), 10)
    print("| what | time | GFLOP/s |\n|---|---|---|")
    print(f"| one update of {args.seeds} seeds (batch {config.batch_size}, {sizes}), its products' "
          f"{flops / 1e6:.1f} MFLOP | {update * 1e3:.2f} ms | {flops / update / 1e9:.1f} |")
    print(f"| its products alone (the same shapes, one `bmm` call each, nothing between) | "
          f"{products * 1e3:.2f} ms | {flops / products / 1e9:.1f} |")
    print(f"| drawing its replay batch alone ({args.seeds} x {config.batch_size} random rows "
          f"of {buffer_mb:.0f} MB of buffers) | {replay * 1e3:.2f} ms | |")
    print(f"| the rest of it (ReLUs, the loss and its gradient, bias sums, clipping, Adam, the "
          f"calls) | {(update - products - replay) * 1e3:.2f} ms | |")
    print(f"| our portable product ({args.seeds}, {config.batch_size}, {h}) @ ({args.seeds}, {h}, "
          f"{h}) | {ours * 1e6:.0f} us | {shape_flops / ours / 1e9:.1f} |")
    print(f"| torch.bmm (MKL), the same shape | {mkl * 1e6:.0f} us | {shape_flops / mkl / 1e9:.1f} |")
    print(f"| MKL sgemm 1024 x 1024, one thread: the core's peak | | {peak / 1e9:.1f} |")
    print(f"\nOne torch thread; load average at the end {os.getloadavg()[0]:.2f}.")


if __name__ == "__main__":
    main()
