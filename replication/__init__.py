"""coverage-drl: a replication of Kusari, *Assessing and Accelerating Coverage in Deep
Reinforcement Learning* (arXiv 2012.00724).

The numerical core (`replication.coverage`, `replication.starts`) imports no environment;
`replication.adapters` owns each environment's start-state rules and `replication.highway` the
start-placing highway-env subclasses. See the README's map for every module.

Importing the package first pins every numerical library to one code path
(`replication.codepaths`), so the same seed gives the same bytes on any x86-64 CPU with AVX2.
"""

from replication.codepaths import pin as _pin

_pin()

from replication.coverage import (  # noqa: E402  (after the pinning, which must come first)
    CoverageTracker,
    OccupancyGrid,
    ReferenceMap,
    approximate_pseudo_coverage,
)

__all__ = ["CoverageTracker", "OccupancyGrid", "ReferenceMap", "approximate_pseudo_coverage"]
__version__ = "0.1.0"
