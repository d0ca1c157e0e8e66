"""Does our DQN learn as stable-baselines3's does at the same settings? A 50-seed study.

``python benchmarks/dqn_vs_sb3.py [--seeds 50] [--episodes 1000] [--margin 30]`` writes
``benchmarks/dqn_vs_sb3_result.md``.

`benchmarks/dqn.py`'s parity runs (20 seeds each) found our returns over episodes 901-1000 above
SB3's with an interval excluding 0. The update-level test (`tests/test_sb3_parity.py`) shows the
same updates given the same data, so a difference would come from what that test holds fixed:
the random streams (exploration, replay sampling, the env's starts), the order of the target
update and the gradient phase at a step due both (SB3 updates the target first;
`DQNConfig.sb3_target_order`), or the epsilon schedule's timing. Fixed before its runs:

- three arms of `--seeds` seeds each, 1000 episodes, the classic DQN of `DQNConfig()`: SB3's DQN;
  ours; ours with ``sb3_target_order=True`` (SB3's target order, so the one difference of order
  the update test names is removed);
- per seed, the mean training return of episodes 901-1000 (``last``, the paper's metric) and of
  episodes 1-1000 (``all``);
- each pair of arms compared by the difference of means with a 95 % percentile bootstrap interval
  over seeds (independent samples: SB3 seeds its env through gymnasium, ours through named
  streams, so no seed pairs across implementations; the two arms of ours share seeds, and their
  difference is also given paired); parity within ``--margin`` return points is shown when the
  interval lies inside it.
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
from pathlib import Path

import replication  # noqa: F401  (first: its code-path pins act before numpy loads)
import numpy as np
from scipy.stats import bootstrap

sys.path.insert(0, str(Path(__file__).resolve().parent))
import dqn as bench  # noqa: E402  (benchmarks/dqn.py: the SB3 and our runs, pinned)

from replication.dqn import DQNConfig  # noqa: E402

RESULT = Path(__file__).with_name("dqn_vs_sb3_result.md")


def _interval(a: np.ndarray, b: np.ndarray, paired: bool) -> tuple[float, float, float]:
    if paired:
        d = a - b
        ci = bootstrap((d,), np.mean, n_resamples=10_000, confidence_level=0.95,
                       method="percentile", random_state=0).confidence_interval
        return float(d.mean()), float(ci.low), float(ci.high)
    diff = lambda x, y, axis=-1: x.mean(axis=axis) - y.mean(axis=axis)  # noqa: E731
    ci = bootstrap((a, b), diff, vectorized=True, n_resamples=10_000, confidence_level=0.95,
                   method="percentile", random_state=0).confidence_interval
    return float(diff(a, b)), float(ci.low), float(ci.high)


def _metrics(returns: list[list[float]], episodes: int) -> dict[str, np.ndarray]:
    last = min(100, episodes)
    return {"last": np.array([np.mean(r[-last:]) for r in returns]),
            "all": np.array([np.mean(r) for r in returns])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--margin", type=float, default=30.0)
    args = parser.parse_args()
    seeds, config = list(range(args.seeds)), DQNConfig()
    sb3_order = dataclasses.replace(config, sb3_target_order=True)
    ours, _, _ = bench._child(bench.ours_run, seeds, args.episodes, None, config)
    ours_sb3, _, _ = bench._child(bench.ours_run, seeds, args.episodes, None, sb3_order)
    sb3 = bench._learning_runs(bench.sb3_run, [(s, args.episodes, None, config) for s in seeds])
    arms = {"ours": _metrics([ours[s] for s in seeds], args.episodes),
            "ours, SB3's target order": _metrics([ours_sb3[s] for s in seeds], args.episodes),
            "SB3": _metrics([run[0] for run in sb3], args.episodes)}
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    lines = [f"Command: `python benchmarks/dqn_vs_sb3.py --seeds {args.seeds} --episodes "
             f"{args.episodes} --margin {args.margin:g}` at `{commit}`. The classic DQN "
             f"(`DQNConfig()`), {args.seeds} seeds per arm, CartPole-v1.", "",
             "| arm | `last`: mean return, episodes 901-1000 (sd) | `all`: mean return, episodes "
             "1-1000 (sd) |", "|---|---|---|"]
    for name, m in arms.items():
        lines.append(f"| {name} | {m['last'].mean():.1f} ({m['last'].std(ddof=1):.1f}) | "
                     f"{m['all'].mean():.1f} ({m['all'].std(ddof=1):.1f}) |")
    lines += ["", "| comparison | metric | difference [95 % CI] | pairing | parity within "
              f"+-{args.margin:g} |", "|---|---|---|---|---|"]
    pairs = (("ours", "SB3", False), ("ours, SB3's target order", "SB3", False),
             ("ours", "ours, SB3's target order", True))
    for a, b, paired in pairs:
        for metric in ("last", "all"):
            d, low, high = _interval(arms[a][metric], arms[b][metric], paired)
            shown = -args.margin <= low and high <= args.margin
            lines.append(f"| {a} - {b} | `{metric}` | {d:+.1f} [{low:+.1f}, {high:+.1f}] | "
                         f"{'paired by seed' if paired else 'independent samples'} | "
                         f"{'shown' if shown else 'not shown'} |")
    lines += ["", "Intervals: percentile bootstrap over seeds (10,000 resamples, seed 0), of the "
              "difference of the arms' means."]
    RESULT.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
