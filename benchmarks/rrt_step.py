"""Which RRT step spreads the tree best in each env's box: ``python benchmarks/rrt_step.py``.

The coverage selector grows one RRT node per exploring episode: with epsilon 1 decaying by 0.998,
about 430 of 1000 episodes explore. For each candidate step (box-normalized) this grows 430 nodes
from the env's root, 5 times with different seeds, and measures the **dispersion**: the mean
distance (normalized units) from 20,000 uniform probe points of the box to their nearest node —
lower is better spread. Also: the share of probes within 0.25 of a node. Each env's default
(`replication.experiment.config`) is the **smallest step whose mean dispersion is within 1 % of the lowest**
(a longer step than needed only coarsens the tree near the root); the output is kept in
`benchmarks/rrt_step_result.md`.
"""

from __future__ import annotations

import replication  # noqa: F401  (first: its code-path pins act before numpy loads)
import numpy as np
from scipy.spatial import cKDTree

from replication.envs.adapters import CartPoleAdapter, HighwayAdapter
from replication.starts import RRT

STEPS = (0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0)
NODES, PROBES, REPEATS = 430, 20_000, 5


def dispersion(adapter, step: float, seed: int) -> tuple[float, float]:
    tree = RRT(adapter.low, adapter.high, step, adapter.root, seed=seed)
    for _ in range(NODES - 1):
        tree.grow()
    unit = tree.normalize(tree.nodes)
    probes = np.random.default_rng(1000 + seed).random((PROBES, len(adapter.low)))
    distance, _ = cKDTree(unit).query(probes)
    return float(distance.mean()), float(np.mean(distance < 0.25))


def main() -> None:
    for name, adapter in (("cartpole", CartPoleAdapter()), ("highway", HighwayAdapter())):
        print(f"\n## {name} ({len(adapter.low)}-D box), {NODES} nodes, {REPEATS} seeds\n")
        print("| step | mean dispersion | share of probes within 0.25 |")
        print("|---|---|---|")
        results = {}
        for step in STEPS:
            values = np.array([dispersion(adapter, step, s) for s in range(REPEATS)])
            results[step] = values[:, 0].mean()
            print(f"| {step} | {values[:, 0].mean():.4f} ± {values[:, 0].std(ddof=1):.4f} | "
                  f"{values[:, 1].mean():.3f} |")
        lowest = min(results.values())
        chosen = min(step for step, value in results.items() if value <= 1.01 * lowest)
        print(f"\nchosen step (smallest within 1 % of the lowest dispersion): {chosen}")


if __name__ == "__main__":
    main()
