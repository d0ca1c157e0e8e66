"""Start-state methods by name: what ``TrainConfig.method`` means, and each method's parameters.

A method is registered once (`register`) with a factory ``(params, adapter, seeds) -> one
StartSelector per seed`` (None: the env's own starts) and the frozen dataclass of its own
parameters, which ``TrainConfig.starts`` holds. A new method with new parameters is one
`register` call: neither `TrainConfig`, the loop nor the engine changes. Every selector is seeded
from its seed's ``starts`` stream.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from replication.seeding import stream
from replication.starts import DEFAULT_SIGMA, DEFAULT_STEP, StartStateSelector, UniformStartSelector
from replication.validation import Registry

__all__ = ["METHODS", "Method", "NoParams", "CoverageParams", "register", "registered", "method",
           "make_selectors", "dessca_resolution"]


@dataclass(frozen=True)
class NoParams:
    """The parameters of a method that has none of its own."""


@dataclass(frozen=True)
class CoverageParams:
    """The paper's RRT / perturbation selector (Algorithm 2), box-normalized."""

    rrt_step: float = DEFAULT_STEP
    """RRT step (our assumption: the paper gives none; highway's default: `HIGHWAY_RRT_STEP`)."""
    sigma: float = DEFAULT_SIGMA
    """Exploitation perturbation scale (our assumption)."""
    start_epsilon: float = 1.0
    """Initial exploration probability of the epsilon-greedy choice (the paper: 1)."""
    epsilon_decay: float = 0.998
    """Epsilon's decay per episode (the paper: 0.998)."""

    def __post_init__(self) -> None:
        if not (self.rrt_step > 0 and self.sigma > 0):
            raise ValueError(f"rrt_step and sigma must be positive, got {self.rrt_step}, {self.sigma}")
        if not 0 <= self.start_epsilon <= 1:
            raise ValueError(f"start_epsilon must lie in [0, 1], got {self.start_epsilon}")
        if not 0 < self.epsilon_decay <= 1:
            raise ValueError(f"epsilon_decay must lie in (0, 1], got {self.epsilon_decay}")


@dataclass(frozen=True)
class Method:
    """A registered start method: its selector factory and the class of its parameters.

    Example:

        >>> from replication.experiment.registries import method_spec
        >>> method_spec("coverage").params.__name__  # a Method: its selectors' factory, its parameters
        'CoverageParams'
    """

    make: Callable[[Any, Any, list[int]], list | None]
    """``(params, adapter, seeds) -> one selector per seed``, or None for the env's own starts."""
    params: type = NoParams
    """The frozen dataclass of its parameters (its defaults are the method's defaults)."""


_REGISTRY = Registry("method")


def register(name: str, make: Callable[[Any, Any, list[int]], list | None],
             params: type = NoParams) -> None:
    """Make `name` a value of ``TrainConfig.method``; a name is registered once.

    Example:

        >>> from replication.experiment.registries import method_spec, methods, register_method
        >>> from replication.starts import UniformStartSelector
        >>> register_method("my-uniform", lambda params, adapter, seeds: [UniformStartSelector(adapter.low, adapter.high, seed=s) for s in seeds])
        >>> "my-uniform" in methods()
        True
    """
    _REGISTRY.add(name, Method(make, params))


def registered() -> tuple[str, ...]:
    """Every registered method's name: `METHODS` and any registered since.

    Example:

        >>> from replication.experiment.registries import methods
        >>> methods()[:4]
        ('baseline', 'coverage', 'uniform', 'dessca')
    """
    return _REGISTRY.names()


def method(name: str) -> Method:
    """The registered method `name`, or a ValueError naming the registered ones.

    Example:

        >>> from replication.experiment.registries import method_spec
        >>> method_spec("baseline").make(None, None, [0, 1]) is None  # the env's own starts
        True
    """
    return _REGISTRY.lookup(name)


def _coverage(params: CoverageParams, adapter: Any, seeds: list[int]) -> list:
    return [StartStateSelector(adapter.low, adapter.high, adapter.root, params.rrt_step,
                               params.sigma, params.start_epsilon, params.epsilon_decay,
                               seed=stream(seed, "starts")) for seed in seeds]


def _uniform(params: NoParams, adapter: Any, seeds: list[int]) -> list:
    return [UniformStartSelector(adapter.low, adapter.high, seed=stream(seed, "starts"))
            for seed in seeds]


def dessca_resolution(dimensions: int) -> int:
    """DESSCA's cells per dimension in its discrete mode: 20 in a 2-D box; 3 in a larger one
    (3^9 = 19683 cells in highway's 9-D box, one per lane), where its continuous mode (a kalepy
    KDE and a particle swarm per proposal) costs over ten times more per proposal
    (``figures/dessca_cost.md``)."""
    return 20 if dimensions <= 2 else 3


def _dessca(params: NoParams, adapter: Any, seeds: list[int]) -> list:
    """DESSCA over the same box, in its discrete mode (`dessca_resolution`)."""
    from replication.methods.dessca import DesscaStartSelector

    resolution = dessca_resolution(len(adapter.low))
    return [DesscaStartSelector(adapter.low, adapter.high, seed=stream(seed, "starts"),
                                disc_resolution=resolution) for seed in seeds]


register("baseline", lambda params, adapter, seeds: None)
register("coverage", _coverage, CoverageParams)
register("uniform", _uniform)
register("dessca", _dessca)

METHODS = registered()
"""The four methods compared throughout: ``baseline`` (the env's own starts), ``coverage`` (the
paper's RRT / perturbation selector), ``uniform`` (starts uniform over the same box: the control
the paper lacks), ``dessca`` (the peer method DESSCA from its own package,
`replication.methods.dessca`). Other registered methods are in `registered`."""


def make_selectors(config: Any, adapter: Any, seeds: list[int]) -> list | None:
    """One start selector per seed for `config.method` with its parameters ``config.starts``
    (None: the env's own starts)."""
    return method(config.method).make(config.starts, adapter, seeds)
