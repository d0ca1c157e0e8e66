"""The confirmatory protocol: what decides whether the paper's two CartPole claims replicate.

Everything that affects a primary number is fixed here, in code, before the runs that test it
(the commit that adds this module precedes the one that adds its results): the seeds, the scale,
the measures and their settings, the endpoints, the comparisons, the tests and the families
whose p-values are Holm-adjusted. The confirmatory seeds (`CONFIRMATORY_SEEDS`) were never
looked at before; they are used for these endpoints only, never to choose anything. Every other
number the project prints (seeds 0-49 and the other notebooks) is exploratory: it is not
corrected for multiplicity, and it is where the choices below came from.

Claim 1, "+19.5 % APC at episode 1000", is tested three ways, so that the verdict rests neither on
one map nor on t-SNE: the paper's own per-batch APC, reference-mode APC under balanced maps, and
occupied cells of a lattice in the standardized raw state space. Claim 2, "+42.3 % reward per
episode", is tested by the paper's own metric and three secondaries that an end-of-run collapse
of the learner cannot decide (`ENDPOINTS`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from replication.experiment.config import CoverageConfig, TrainConfig

__all__ = ["CONFIRMATORY_SEEDS", "EXPLORATORY_SEEDS", "METHODS", "COMPARISONS", "PAPER",
           "ALPHA", "CONFIDENCE", "Endpoint", "ENDPOINTS", "FAMILIES", "Protocol", "PROTOCOL",
           "endpoint"]

CONFIRMATORY_SEEDS = tuple(range(100, 150))
"""Fresh seeds for the primary endpoints only (50 per method, as the paper's 50 runs)."""

EXPLORATORY_SEEDS = tuple(range(0, 50))
"""The seeds every earlier result and every choice of this protocol came from."""

METHODS = ("baseline", "coverage", "uniform")
"""The methods trained on the confirmatory seeds: the paper's two and the uniform-start control."""

COMPARISONS = (("coverage", "baseline"), ("coverage", "uniform"))
"""(treatment, control): the paper's claim, and whether the RRT adds anything to spreading the
starts uniformly over the same box (the exploratory finding was that it does not)."""

PAPER = {"apc": 19.5, "reward": 42.3}
"""The paper's reported increases of coverage over the original method at episode 1000, percent."""

ALPHA = 0.05
"""Family-wise error rate of each claim's family (Holm)."""

CONFIDENCE = 0.95
"""Confidence level of every interval."""


@dataclass(frozen=True)
class Endpoint:
    """One primary endpoint: a per-seed number compared between two methods."""

    key: str
    """Its column in the per-seed table (`replication.analysis.verdict`)."""
    claim: str
    """``apc`` or ``reward``: the paper claim it tests (and its Holm family)."""
    name: str
    """How tables name it."""
    question: str
    """The question its number answers."""
    difference: str
    """What its absolute difference is in (``percentage points``, ``cells``, ``return``...)."""
    paper: bool = False
    """Whether the paper's number (`PAPER` of its claim) is a value of this measure, so that the
    verdict can say whether our interval holds it."""
    higher_is_better: bool = True
    """False for a time-to-threshold (fewer episodes is better)."""


ENDPOINTS = (
    Endpoint("apc_per_batch", "apc", "APC, per-batch t-SNE fits (the paper's measure)",
             "Does the paper's own measure, APC of a t-SNE fit per batch of every stored state, "
             "rise by episode 1000?", "percentage points", paper=True),
    Endpoint("apc_balanced", "apc", "APC, reference mode, balanced maps",
             "Does APC rise when every batch is placed into maps fitted on both compared "
             "methods' states in equal shares (5 map seeds)?", "percentage points", paper=True),
    Endpoint("lattice", "apc", "occupied cells of the standardized state lattice",
             "Do the runs visit more cells of a fixed lattice in the raw state space, with no "
             "t-SNE and no reference region?", "cells"),
    Endpoint("reward", "reward", "training return, last 100 episodes (the paper's metric)",
             "Is the mean training return of episodes 901-1000 higher?", "return", paper=True),
    Endpoint("greedy_best", "reward", "best greedy checkpoint, re-evaluated on fresh episodes",
             "Is the best network a run produced better, judged on greedy episodes that did "
             "not choose it?", "return"),
    Endpoint("episodes_to_solve", "reward", "episodes until a greedy evaluation reaches 475",
             "Does a run reach CartPole's solved level sooner (restricted mean, censored at "
             "the budget)?", "episodes", higher_is_better=False),
    Endpoint("greedy_auc", "reward", "greedy return, mean over the first 400 episodes",
             "Is the greedy return higher early, where the exploratory runs peaked (around "
             "episode 250)?", "return"),
)
"""Every primary endpoint; each is tested for every pair of `COMPARISONS`."""

FAMILIES = ("apc", "reward")
"""Holm families: one per claim, over its endpoints times `COMPARISONS`."""


def endpoint(key: str, endpoints: tuple[Endpoint, ...] = ENDPOINTS) -> Endpoint:
    """The endpoint named `key` among `endpoints` (this protocol's by default), or a ValueError
    naming the known ones."""
    for e in endpoints:
        if e.key == key:
            return e
    raise ValueError(f"unknown endpoint {key!r}; known: {[e.key for e in endpoints]}")


@dataclass(frozen=True)
class Protocol:
    """The scale and the settings of every measure of the confirmatory study."""

    seeds: tuple[int, ...] = CONFIRMATORY_SEEDS
    """Seeds per method (`CONFIRMATORY_SEEDS`)."""
    episodes: int = 1000
    """Episodes per run (the paper: 1000)."""
    k: int = 100
    """Episodes per APC batch (the paper: 100)."""
    states_per_batch: int = 2000
    """Visited states stored per batch and run (the project's cap for CartPole)."""
    per_batch_fit_states: int = 2000
    """States of each per-batch t-SNE fit: every stored state of the batch, as the paper embeds
    every visited state of the batch; the exploratory fit-size study showed that smaller fits
    (300 states) change the increase."""
    cell_size: float = 2.0
    """APC cell side in t-SNE units (the project's default, from the exploratory seeds)."""
    map_states: int = 5000
    """States of each balanced map: half from each compared method's stored states (all seeds,
    all batches)."""
    map_seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    """Seeds of the balanced maps (the sample of pooled states and the t-SNE fit)."""
    lattice_cells: tuple[float, ...] = (0.25, 0.5, 1.0)
    """Lattice cell sides, in standard deviations of default-start random-policy states."""
    lattice_primary: float = 0.5
    """The lattice cell side of the primary endpoint (the others are sensitivity rows)."""
    lattice_states: int = 5000
    """Default-start random-policy states whose mean and sd standardize the lattice."""
    eval_every: int = 50
    """Training episodes between greedy evaluations (from CartPole's default starts)."""
    selection_episodes: int = 10
    """Greedy episodes per evaluation that choose the best checkpoint."""
    fresh_episodes: int = 10
    """Further greedy episodes per evaluation, from their own streams, that score the chosen
    checkpoint: the maximum over noisy snapshots is biased upward, a fresh score is not."""
    last: int = 100
    """Episodes of the paper's reward metric (the last 100 of the run)."""
    solved: float = 475.0
    """CartPole-v1's reward threshold, for the time-to-solve endpoint."""
    early_episodes: int = 400
    """Training episodes of the early greedy AUC."""
    permutations: int = 100_000
    """Sign patterns of the Monte Carlo sign-flip test (`stats.sign_flip_test`)."""
    resamples: int = 5000
    """Bootstrap resamples of every interval."""
    stat_seed: int = 0
    """Seed of the bootstrap and permutation draws."""

    def __post_init__(self) -> None:
        from replication.validation import check_int

        for name in ("episodes", "k", "states_per_batch", "per_batch_fit_states", "map_states",
                     "lattice_states", "eval_every", "selection_episodes", "fresh_episodes",
                     "last", "early_episodes", "permutations", "resamples"):
            check_int(getattr(self, name), name, minimum=1)
        if len(self.seeds) < 2 or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be at least 2 distinct seeds, got {self.seeds}")
        if self.lattice_primary not in self.lattice_cells:
            raise ValueError(f"lattice_primary={self.lattice_primary} must be one of "
                             f"lattice_cells={self.lattice_cells}")
        if not self.map_seeds:
            raise ValueError("map_seeds must hold at least one seed")

    @property
    def confirmatory(self) -> bool:
        """Whether this is the protocol as fixed (`PROTOCOL`): only then are its rows primary."""
        return self == PROTOCOL

    def train_config(self, method: str) -> "TrainConfig":
        """The training config of `method` (defaults of CartPole and of the method otherwise)."""
        from replication.experiment.config import TrainConfig

        return TrainConfig(method=method, episodes=self.episodes, k=self.k,
                           states_per_batch=self.states_per_batch, eval_every=self.eval_every,
                           eval_episodes=self.selection_episodes + self.fresh_episodes)

    def per_batch(self) -> "CoverageConfig":
        """The APC pass of the paper's measure."""
        from replication.experiment.config import CoverageConfig

        return CoverageConfig(cell_size=self.cell_size, modes=("per-batch",),
                              per_batch_fit_states=self.per_batch_fit_states,
                              embedding_seeds=())

    def balanced_maps(self, treatment: str, control: str) -> list["CoverageConfig"]:
        """The APC passes of reference mode for the comparison `treatment` vs `control`: one per
        map seed, each map pooling the two methods' stored states in equal shares."""
        from replication.experiment.config import CoverageConfig

        return [CoverageConfig(cell_size=self.cell_size, modes=("reference",),
                               reference="pooled", pooled_methods=(treatment, control),
                               reference_states=self.map_states, reference_seed=seed,
                               embedding_seeds=()) for seed in self.map_seeds]

    def scaled(self, **changes: object) -> "Protocol":
        """This protocol at another scale (smoke tests): its rows are then not confirmatory."""
        return replace(self, **changes)


PROTOCOL = Protocol()
"""The protocol as fixed before the confirmatory runs."""
