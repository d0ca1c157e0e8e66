"""openTSNE's own fit against ours (`replication.fast.tsne_descent`): ``python benchmarks/tsne_descent.py``.

Same states, same settings (`replication.coverage.DEFAULT_TSNE`, exact neighbours, 125 + 250
iterations, one thread), same precomputed affinities; the only difference is who runs the
Barnes-Hut gradient descent: openTSNE's ``gradient_descent`` (Python loop over Cython kernels) or
ours (the loop compiled whole with numba). Prints, per map size, the median wall time of each
over several fits in this one run, the ratio, and whether every fit gave the same bytes. 300
states is the sweep's per-batch fit, 2000 `CoverageTracker`'s default, 5000 a reference map.
"""

from __future__ import annotations

import sys
import time

import replication  # noqa: F401  (first: its code-path pins act before numpy loads)
import gymnasium as gym
import numpy as np
import openTSNE

from replication.fast import tsne_descent
from replication.coverage import (DEFAULT_TSNE, _affinities, _effective_perplexity,
                                  _standardizer)
from replication.envs.rollouts import random_rollout_states

SIZES = {300: 9, 2000: 3, 5000: 3}
"""Map size: fits timed per implementation (alternating, so drifts of the host hit both)."""


def cartpole_states(n: int, seed: int) -> np.ndarray:
    """`n` random-policy CartPole states from the env's own starts, standardized as
    `replication.coverage` standardizes a per-batch fit's states."""
    states = random_rollout_states(gym.make("CartPole-v1"), None, n, seed)
    mean, scale = _standardizer(states, True)
    return (states - mean) / scale


def timed_fit(cls, x: np.ndarray, seed: int) -> tuple[float, bytes]:
    perplexity = _effective_perplexity(len(x), 30.0)
    affinities = _affinities(x, perplexity, 1)
    start = time.perf_counter()
    embedding = cls(perplexity=perplexity, random_state=seed, **DEFAULT_TSNE).fit(
        x, affinities=affinities)
    return time.perf_counter() - start, np.asarray(embedding).tobytes()


def main() -> None:
    from replication.experiment.provenance import run_header

    print(run_header(" ".join(["python benchmarks/tsne_descent.py", *sys.argv[1:]])))
    timed_fit(tsne_descent.TSNE, cartpole_states(50, 0), 0)  # compile (or load numba's cache)
    print(f"openTSNE {openTSNE.__version__}, settings {dict(DEFAULT_TSNE)}\n")
    print("| states | fits | openTSNE's loop (s) | ours (s) | ratio | same bytes |")
    print("|---|---|---|---|---|---|")
    for n, fits in SIZES.items():
        theirs, ours, same = [], [], True
        for seed in range(fits):
            x = cartpole_states(n, seed)
            t_theirs, b_theirs = timed_fit(openTSNE.TSNE, x, seed)
            t_ours, b_ours = timed_fit(tsne_descent.TSNE, x, seed)
            theirs.append(t_theirs)
            ours.append(t_ours)
            same &= b_theirs == b_ours
        a, b = np.median(theirs), np.median(ours)
        print(f"| {n} | {fits} | {a:.3f} | {b:.3f} | **{a / b:.2f}x** | {'yes' if same else 'NO'} |")
    print("\nMedian seconds per fit (affinities excluded, initialization and both optimization "
          "phases included), one process, one thread.")


if __name__ == "__main__":
    main()
