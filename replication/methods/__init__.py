"""Start-state methods by name: what ``TrainConfig.method`` means.

A method is a factory ``(config, adapter, seeds) -> one StartSelector per seed`` (or None for
the env's own starts). A new method (DESSCA, say) is one entry here; neither the loop nor the
engine changes. Every selector is seeded from its seed's ``starts`` stream.
"""

from __future__ import annotations

from typing import Any, Callable

from replication.seeding import stream
from replication.starts import StartStateSelector, UniformStartSelector

__all__ = ["METHODS", "make_selectors", "dessca_resolution"]


def _coverage(config: Any, adapter: Any, seeds: list[int]) -> list:
    return [StartStateSelector(adapter.low, adapter.high, adapter.root, config.rrt_step,
                               config.sigma, config.start_epsilon, config.epsilon_decay,
                               seed=stream(seed, "starts")) for seed in seeds]


def _uniform(config: Any, adapter: Any, seeds: list[int]) -> list:
    return [UniformStartSelector(adapter.low, adapter.high, seed=stream(seed, "starts"))
            for seed in seeds]


def dessca_resolution(dimensions: int) -> int:
    """DESSCA's cells per dimension in its discrete mode: 20 in a 2-D box; 3 in a larger one
    (3^9 = 19683 cells in highway's 9-D box, one per lane), where its continuous mode (a kalepy
    KDE and a particle swarm per proposal) costs over ten times more per proposal
    (``figures/dessca_cost.md``)."""
    return 20 if dimensions <= 2 else 3


def _dessca(config: Any, adapter: Any, seeds: list[int]) -> list:
    """DESSCA over the same box, in its discrete mode (`dessca_resolution`)."""
    from replication.methods.dessca import DesscaStartSelector

    resolution = dessca_resolution(len(adapter.low))
    return [DesscaStartSelector(adapter.low, adapter.high, seed=stream(seed, "starts"),
                                disc_resolution=resolution) for seed in seeds]


_FACTORIES: dict[str, Callable[[Any, Any, list[int]], list | None]] = {
    "baseline": lambda config, adapter, seeds: None,
    "coverage": _coverage,
    "uniform": _uniform,
    "dessca": _dessca,
}

METHODS = tuple(_FACTORIES)
"""``baseline`` (the env's own starts), ``coverage`` (the paper's RRT / perturbation selector),
``uniform`` (starts uniform over the same box: the control the paper lacks), ``dessca`` (the
peer method DESSCA from its own package, `replication.methods.dessca`)."""


def make_selectors(config: Any, adapter: Any, seeds: list[int]) -> list | None:
    """One start selector per seed for `config.method` (None: the env's own starts)."""
    if config.method not in _FACTORIES:
        raise ValueError(f"unknown method {config.method!r}: choose one of {METHODS}")
    return _FACTORIES[config.method](config, adapter, seeds)
