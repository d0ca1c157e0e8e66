"""coverage-drl: a replication of Kusari, *Assessing and Accelerating Coverage in Deep
Reinforcement Learning* (arXiv 2012.00724).

The paper's algorithms sit at the top: APC (`replication.coverage`, Algorithm 1), the RRT /
perturbation start selector (`replication.starts`, Algorithm 2) and the DQN (`replication.dqn`);
the numerical core imports no environment. Everything else lives in a subpackage by concern:
`methods` (start methods by name), `envs` (environments), `experiment` (config, engine, store),
`fast` (exact rewrites of other libraries' code), `analysis` (statistics, reports, plots) and
`tools` (CLI, reproduce, notebook guard). The README's map lists every module.

Importing the package first pins every numerical library to one code path
(`replication.experiment.codepaths`), so the same seed gives the same bytes on any x86-64 CPU with AVX2.
"""

from replication.experiment.codepaths import pin as _pin

_pin()

from replication.coverage import (  # noqa: E402  (after the pinning, which must come first)
    CoverageTracker,
    OccupancyGrid,
    ReferenceMap,
    approximate_pseudo_coverage,
)

__all__ = ["CoverageTracker", "OccupancyGrid", "ReferenceMap", "approximate_pseudo_coverage"]
__version__ = "0.1.0"
