"""coverage-drl: a replication of Kusari, *Assessing and Accelerating Coverage in Deep
Reinforcement Learning* (arXiv 2012.00724).

The numerical core (`replication.coverage`, `replication.starts`) imports no environment;
`replication.adapters` owns each environment's start-state rules and `replication.highway` the
start-placing highway-env subclasses. See the README's map for every module.
"""

from replication.coverage import (
    CoverageTracker,
    OccupancyGrid,
    ReferenceMap,
    approximate_pseudo_coverage,
)

__all__ = ["CoverageTracker", "OccupancyGrid", "ReferenceMap", "approximate_pseudo_coverage"]
__version__ = "0.1.0"
