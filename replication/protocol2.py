"""The second confirmatory protocol: the questions the first one (`replication.protocol`) left open.

Fixed in code before any of its runs (the commit that adds this module precedes the one that adds
its results), on seeds never used before (`SEEDS`, 200-249). It asks:

1. **Coverage by the agent, not by where episodes start.** The first protocol's measures count
   every stored state, start states included, on a lattice standardized by the default starts'
   spread; so they count mostly where the RRT put the starts. Here only states at step `T` of
   their episode or later count (`Protocol2.min_step`), on a lattice scaled by CartPole's
   termination bounds (`Protocol2.lattice_cell`), in the raw state space and as the paper's
   per-batch APC.
2. **The reward claim under a learner that does not collapse**: the learner chosen before these
   runs by the exploratory learner search of ``03_learners`` (`LEARNER`, `LEARNER_RULE`).
3. **Three comparisons** (`COMPARISONS`), and "the RRT adds nothing over uniform starts" as a
   tested statement: an equivalence test with margins fixed here (`EQUIVALENCE_MARGIN`).
4. **Sensitivity** of the paper's per-batch APC to what the paper leaves unspecified
   (`SENSITIVITY`): perplexity, t-SNE iterations and cell size, each varied alone.
5. **Power** before the runs: the smallest effect each endpoint can detect at n = 50 after Holm,
   from the first study's per-seed variances (`replication.analysis.power`,
   ``figures/protocol2_power.md``, written in the same commit as this module).

Every primary row is tested by a paired sign-flip test, Holm-adjusted within its family
(`FAMILIES`); the sensitivity rows and the field's descriptive statistics (IQM, probability of
improvement, performance profiles) are exploratory.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from replication.protocol import ALPHA, CONFIDENCE, PAPER, Endpoint
from replication.protocol import endpoint as find_endpoint

if TYPE_CHECKING:
    from replication.experiment.config import CoverageConfig, TrainConfig

__all__ = ["SEEDS", "METHODS", "COMPARISONS", "LEARNER", "LEARNER_RULE", "ENDPOINTS", "FAMILIES",
           "EQUIVALENCE", "EQUIVALENCE_MARGIN", "SENSITIVITY", "Setting", "TERMINATION_BOUNDS",
           "Protocol2", "PROTOCOL2", "ALPHA", "CONFIDENCE", "PAPER", "endpoint"]

SEEDS = tuple(range(200, 250))
"""Fresh seeds, never used before this protocol (the first study: 100-149; exploratory: 0-49,
the learner search: 1000-1009)."""

METHODS = ("baseline", "coverage", "uniform")
"""The paper's two methods and the uniform-start control over the same box."""

COMPARISONS = (("coverage", "baseline"), ("coverage", "uniform"), ("uniform", "baseline"))
"""(treatment, control): the paper's claim; whether the RRT adds anything to uniform starts; and
whether spreading the starts alone does what the paper credits to coverage maximization."""

LEARNER = "double"
"""The DQN variant of every run, named as in `replication.analysis.learners.candidates`: Double
DQN, otherwise the classic settings (``DQNConfig(double_q=True)``), chosen by `LEARNER_RULE`."""

LEARNER_RULE = ("the winner of 03_learners' search for a stable learner (tuning seeds "
                "1000-1009, baseline only, criterion `learners.CRITERION`: mean greedy return "
                "over the second half of a 100k-step budget), as committed in "
                "figures/learners_forest.json ('stable') before this protocol")
"""How `LEARNER` was chosen: from exploratory seeds only, before any run of this protocol."""

TERMINATION_BOUNDS = (2.4, 0.2095)
"""CartPole-v1's termination bounds on the cart position (m) and the pole angle (rad, 12 deg)."""

ENDPOINTS = (
    Endpoint("agent_lattice", "coverage",
             "agent coverage: occupied cells of the termination-bound lattice, states from step 20",
             "Do the agents reach more of the state space after the start, counted on a fixed "
             "lattice in the raw state space?", "cells"),
    Endpoint("agent_apc", "coverage",
             "agent coverage: per-batch APC of the states from step 20",
             "Does the paper's own measure rise when the states of the first 20 steps of every "
             "episode (where the start method placed the system) are left out?",
             "percentage points"),
    Endpoint("reward", "reward", "training return, last 100 episodes (the paper's metric)",
             "Under a learner that does not collapse, is the mean training return of episodes "
             "901-1000 higher?", "return", paper=True),
    Endpoint("greedy_best", "reward", "best greedy checkpoint, re-evaluated on fresh episodes",
             "Is the best network a run produced better, judged on greedy episodes that did "
             "not choose it?", "return"),
    Endpoint("greedy_final", "reward", "greedy return of the final network, fresh episodes",
             "Is the network a run ends with better, from the env's default starts?", "return"),
)
"""Every primary endpoint; each is tested for every pair of `COMPARISONS`."""

FAMILIES = ("coverage", "reward")
"""Holm families: coverage by the agent (2 endpoints x 3 comparisons), reward (3 x 3)."""

EQUIVALENCE = ("coverage", "uniform")
"""The comparison of the equivalence test: does the RRT add nothing to uniform starts?"""

EQUIVALENCE_MARGIN = {"agent_lattice": 9.75, "agent_apc": 9.75, "reward": 21.15}
"""Equivalence margins, percent of uniform's mean: half the paper's claimed effect of coverage
maximization (+19.5 % coverage, +42.3 % reward). Equivalence is established when the
(1 - 2 alpha / m) paired bootstrap interval of the increase lies inside (-margin, +margin), two
one-sided tests at alpha / m each, Bonferroni over the m = 3 endpoints."""


@dataclass(frozen=True)
class Setting:
    """One t-SNE setting of the sensitivity grid (per-batch APC of every stored state)."""

    label: str
    perplexity: float = 30.0
    """openTSNE perplexity (ours: 30, openTSNE's default)."""
    n_iter: int = 250
    """Iterations after early exaggeration (ours: 250, half of openTSNE's 500)."""
    fit_states: int = 2000
    """States per fit (the first protocol's 2000: every stored state of the batch)."""
    cell_sizes: tuple[float, ...] = (2.0,)
    """Cell sides at which APC is counted from the same fits (ours: 2.0)."""


SENSITIVITY = (
    Setting("ours", cell_sizes=(1.0, 2.0, 4.0)),
    Setting("perplexity 15", perplexity=15.0),
    Setting("perplexity 60", perplexity=60.0),
    Setting("iterations 500", n_iter=500),
)
"""Each value the paper leaves unspecified, varied alone around ours (cell side 1 and 4 from the
fits of ours). Coverage vs baseline at episode 1000, exploratory: does the conclusion about the
paper's +19.5 % survive each setting?"""


def endpoint(key: str) -> Endpoint:
    """The endpoint named `key`, or a ValueError naming the known ones."""
    return find_endpoint(key, ENDPOINTS)


@dataclass(frozen=True)
class Protocol2:
    """The scale and the settings of every measure of the second confirmatory study."""

    seeds: tuple[int, ...] = SEEDS
    """Seeds per method (`SEEDS`)."""
    episodes: int = 1000
    """Episodes per run (the paper: 1000)."""
    k: int = 100
    """Episodes per APC batch (the paper: 100)."""
    states_per_batch: int = 2000
    """Visited states stored per batch and run, each with its episode step."""
    min_step: int = 20
    """T: states at this step of their episode or later are the agent's (0: the start state).
    About a random policy's episode from CartPole's default starts (median 19, mean 22.8 steps
    over 2000 episodes of gymnasium's CartPole-v1): a state this late was kept alive by the
    policy, not placed by the start method."""
    per_batch_fit_states: int = 2000
    """States of each per-batch t-SNE fit of the agent APC (every stored state from step T)."""
    cell_size: float = 2.0
    """APC cell side in t-SNE units (the project's default)."""
    lattice_cell: float = 0.1
    """Lattice cell side along position and angle, as a fraction of `TERMINATION_BOUNDS` (20
    cells across each allowed range); the velocities, which have no bound, keep the first
    protocol's units: `lattice_velocity_sd` default-start random-policy standard deviations."""
    lattice_velocity_sd: float = 0.5
    """Lattice cell side along the two velocities, in sd of default-start random-policy states."""
    lattice_states: int = 5000
    """Default-start random-policy states whose sd gives the velocities' unit."""
    eval_every: int = 50
    """Training episodes between greedy evaluations (from CartPole's default starts)."""
    selection_episodes: int = 10
    """Greedy episodes per evaluation that choose the best checkpoint."""
    fresh_episodes: int = 10
    """Further greedy episodes per evaluation that score it (and the final network)."""
    last: int = 100
    """Episodes of the paper's reward metric (the last 100 of the run)."""
    sensitivity_seeds: int = 20
    """The first this many `seeds` of coverage and baseline enter the sensitivity grid (each
    setting refits every batch of every run)."""
    permutations: int = 100_000
    """Sign patterns of the Monte Carlo sign-flip test."""
    resamples: int = 5000
    """Bootstrap resamples of every interval."""
    stat_seed: int = 0
    """Seed of the bootstrap and permutation draws."""

    def __post_init__(self) -> None:
        from replication.validation import check_int, check_positive

        for name in ("episodes", "k", "states_per_batch", "per_batch_fit_states",
                     "lattice_states", "eval_every", "selection_episodes", "fresh_episodes",
                     "last", "sensitivity_seeds", "permutations", "resamples"):
            check_int(getattr(self, name), name, minimum=1)
        check_int(self.min_step, "min_step", minimum=0)
        for name in ("cell_size", "lattice_cell", "lattice_velocity_sd"):
            check_positive(getattr(self, name), name)
        if len(self.seeds) < 2 or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be at least 2 distinct seeds, got {self.seeds}")
        if self.sensitivity_seeds > len(self.seeds):
            raise ValueError(f"sensitivity_seeds={self.sensitivity_seeds} exceeds the "
                             f"{len(self.seeds)} seeds")

    @property
    def confirmatory(self) -> bool:
        """Whether this is the protocol as fixed (`PROTOCOL2`): only then are its rows primary."""
        return self == PROTOCOL2

    def train_config(self, method: str) -> "TrainConfig":
        """The training config of `method`: `LEARNER`, every state stored with its step."""
        from replication.dqn import DQNConfig
        from replication.experiment.config import TrainConfig

        return TrainConfig(method=method, episodes=self.episodes, k=self.k,
                           states_per_batch=self.states_per_batch, eval_every=self.eval_every,
                           eval_episodes=self.selection_episodes + self.fresh_episodes,
                           record_steps=True, dqn=DQNConfig(double_q=True))

    def agent_apc(self) -> "CoverageConfig":
        """The per-batch APC pass of the states from step `min_step`."""
        from replication.experiment.config import CoverageConfig

        return CoverageConfig(cell_size=self.cell_size, modes=("per-batch",),
                              per_batch_fit_states=self.per_batch_fit_states,
                              embedding_seeds=(), min_step=self.min_step)

    def scaled(self, **changes: object) -> "Protocol2":
        """This protocol at another scale (smoke tests): its rows are then not confirmatory."""
        return replace(self, **changes)


PROTOCOL2 = Protocol2()
"""The second protocol as fixed before its runs."""
