"""Wall time of the paper-scale CartPole sweep: ``python benchmarks/sweep.py [--seeds 50]
[--episodes 1000]``.

Trains baseline, coverage and uniform for every seed (the paper: 50 runs x 2 methods; we add the
uniform control; DESSCA is left out so the number stays comparable with the first wave's 150 runs)
with the common greedy evaluation every 50 episodes (`TrainConfig`'s default) and APC every
k = 100 episodes in both embedding modes on the box reference map, into a fresh temporary store, on
all cores, in one `run_sweep` call as the notebooks make it (training and APC pipelined on one
pool: `replication.experiment.engine._Sweep`), and prints the wall time against the 4-minute target (the
third speed issue's; the earlier ones set 15 and 8).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

from replication.experiment.config import CoverageConfig, TrainConfig
from replication.experiment.engine import run_sweep

TARGET_S = 4 * 60
METHODS = ("baseline", "coverage", "uniform")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--episodes", type=int, default=1000)
    args = parser.parse_args()
    configs = [TrainConfig(method=m, episodes=args.episodes) for m in METHODS]
    with tempfile.TemporaryDirectory() as root:
        start = time.perf_counter()
        run_sweep(configs, list(range(args.seeds)), coverage=CoverageConfig(), root=root)
        wall = time.perf_counter() - start
    runs = len(configs) * args.seeds
    print(f"\nCartPole sweep: {runs} runs x {args.episodes} episodes, APC every 100 episodes in "
          f"both modes, greedy evaluation every 50, {os.cpu_count()} cores, training and APC "
          f"pipelined: {wall:.0f} s = {wall / 60:.1f} min "
          f"(target {TARGET_S / 60:.0f} min: {'met' if wall <= TARGET_S else 'missed'}; "
          f"ratio target/ours {TARGET_S / wall:.2f})")


if __name__ == "__main__":
    main()
