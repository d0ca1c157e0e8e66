"""coverage-drl: a replication of Kusari, *Assessing and Accelerating Coverage in Deep
Reinforcement Learning* (arXiv 2012.00724).

The numerical core (`replication.coverage`, `replication.starts`) imports no environment;
`replication.envs` applies start states to gymnasium's CartPole and highway-env.
"""

from replication.coverage import (
    CoverageTracker,
    OccupancyGrid,
    ReferenceMap,
    approximate_pseudo_coverage,
)

__all__ = ["CoverageTracker", "OccupancyGrid", "ReferenceMap", "approximate_pseudo_coverage"]
__version__ = "0.1.0"
