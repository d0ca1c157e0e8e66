"""What the pinned code paths cost: ``python benchmarks/codepaths.py [--reps 3]``.

Our lockstep DQN (50 CartPole seeds batched, 300 episodes, `DQNConfig` defaults) and SB3's DQN
(one seed, as many episodes) each train in a fresh process pinned to one core with one torch
thread (`benchmarks/dqn.py`'s runners), alternately with the pinned code paths
(`replication.experiment.codepaths.PINNED`) and with every library on the path it picks for this CPU
(``COVERAGE_DRL_UNPINNED=1``, the pinned variables removed). Printed: env steps per second per
seed-step, median of `--reps`, and the ratio pinned / unpinned.
"""

from __future__ import annotations

import os

BASE = dict(os.environ)  # before `replication` (imported by the runners) pins this process

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

HERE = Path(__file__).resolve().parent


def _child(which: str) -> None:
    sys.path.insert(0, str(HERE))
    from dqn import ours_run, sb3_run

    from replication.experiment.codepaths import machine
    from replication.dqn import DQNConfig

    config = DQNConfig()
    if which == "ours":
        _, n, seconds = ours_run(list(range(50)), 300, None, config)
    else:
        _, n, seconds = sb3_run(0, 300, None, config)
    print(json.dumps({"rate": n / seconds, "kernels": machine()["torch_cpu_capability"],
                      "blas": [b.get("architecture") for b in machine()["blas"]]}))


def _run(which: str, pinned: bool) -> dict:
    from replication.experiment.codepaths import PINNED, UNPINNED_ENV

    env = {k: v for k, v in BASE.items() if k not in PINNED and k != UNPINNED_ENV}
    env.update(PINNED if pinned else {UNPINNED_ENV: "1"})
    out = subprocess.run([sys.executable, "-W", "ignore", __file__, "--child", which], env=env,
                         check=True, capture_output=True, text=True, cwd=HERE.parent)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--child", choices=("ours", "sb3"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        return _child(args.child)
    import numpy as np

    rows = []
    for which in ("ours", "sb3"):
        runs = {True: [], False: []}
        for _ in range(args.reps):
            for pinned in (True, False):
                runs[pinned].append(_run(which, pinned))
        med = {p: float(np.median([r["rate"] for r in runs[p]])) for p in runs}
        rows.append(f"| {which} | {med[True]:.0f} ({runs[True][0]['kernels']}, "
                    f"{'/'.join(filter(None, runs[True][0]['blas']))}) | {med[False]:.0f} "
                    f"({runs[False][0]['kernels']}, {'/'.join(filter(None, runs[False][0]['blas']))}) "
                    f"| {med[True] / med[False]:.2f} |")
    commit = subprocess.run(["git", "rev-parse", "--short=7", "HEAD"], capture_output=True,
                            text=True, cwd=HERE.parent).stdout.strip()
    print(f"Command: `python benchmarks/codepaths.py --reps {args.reps}` at `{commit}`, "
          f"{os.cpu_count()} cores; each run alone on one core, one torch thread.\n")
    print("| trainer | pinned: env steps / s per seed-step (torch kernels, BLAS) | unpinned | "
          "pinned / unpinned |\n|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
