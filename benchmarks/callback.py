"""What `CoverageCallback` costs a stable-baselines3 run: ``python benchmarks/callback.py
[--steps 10000] [--k 20]``.

Trains SB3's DQN on CartPole-v1 (the README's snippet, seed 0) for ``--steps`` env steps twice in
this one process, without and with ``CoverageCallback(CoverageTracker(cell_size=2.0), k)``, and
prints the wall time per 1000 env steps of each and their difference (the callback's cost: the
per-step copy of the observation, and one per-batch t-SNE fit every k episodes).
"""

from __future__ import annotations

import argparse
import time

from replication.coverage import CoverageTracker  # first: it pins the numerical code paths
from replication.envs.sb3 import CoverageCallback


def _seconds(steps: int, callback) -> float:
    from stable_baselines3 import DQN

    model = DQN("MlpPolicy", "CartPole-v1", seed=0, device="cpu")
    start = time.perf_counter()
    model.learn(steps, callback=callback)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--k", type=int, default=20)
    args = parser.parse_args()
    plain = _seconds(args.steps, None)
    callback = CoverageCallback(CoverageTracker(cell_size=2.0, seed=0), k=args.k)
    tracked = _seconds(args.steps, callback)
    per = 1000 / args.steps
    print(f"SB3 DQN on CartPole-v1, {args.steps} env steps: {plain * per:.2f} s per 1000 steps "
          f"alone, {tracked * per:.2f} s with CoverageCallback(k={args.k}) "
          f"({len(callback.apc_history)} APC batches): the callback costs "
          f"{(tracked - plain) * per:.2f} s per 1000 steps ({tracked / plain:.2f}x)")


if __name__ == "__main__":
    main()
