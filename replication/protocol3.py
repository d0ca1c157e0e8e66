"""The third confirmatory protocol: the paper's highway-env claim (its Figure 4 a, b).

The paper shows one highway-env run with and without coverage maximization and says the method
"is able to increase the coverage while simultaneously maximizing the cumulative reward per
episode". It gives no number, so this protocol tests the two directions the sentence claims:
coverage up, reward not down (here: up, two-sided). Fixed in code before any of its runs (the
commit that adds this module precedes the one that adds its results), on seeds never used before
(`SEEDS`, 300-319; ``02_highway``'s exploratory runs use 0-9).

- **Methods**: the paper's two and the uniform-start control over the same box, the three
  comparisons of the second CartPole protocol (`COMPARISONS`).
- **Env and learner**: ``highway-fast-v0`` (``02_highway``'s default, highway-env's own faster
  variant) and ``02_highway``'s DQN, highway-env's documented stable-baselines3 recipe (the
  registry's defaults, `replication.envs.registry`); 300 episodes per run, ``02_highway``'s scale.
- **Coverage** two ways: the paper's APC in reference mode under balanced maps (each map pools
  the three methods' stored states in equal shares, so no method's region is favoured by
  construction; the per-seed value is the mean over `Protocol3.map_seeds` maps), and coverage
  by the agent after the start: the paper's per-batch APC of the states at step `MIN_STEP` of
  their episode or later (as the second CartPole protocol counts it).
- **Reward** four ways: the training return of the last 100 episodes (the paper's metric), the
  best greedy checkpoint re-evaluated on fresh episodes, and the fresh greedy return early
  (checkpoints of the first half of training) and late (the second half).

Every row is tested by a paired sign-flip test, Holm-adjusted within its family (`FAMILIES`).
With no number in the paper, a verdict is about the sign only; what the intervals exclude is
stated beside each row.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from replication.protocol import ALPHA, CONFIDENCE, Endpoint
from replication.protocol import endpoint as find_endpoint

if TYPE_CHECKING:
    from replication.experiment.config import CoverageConfig, TrainConfig

__all__ = ["SEEDS", "METHODS", "COMPARISONS", "ENV", "ENV_ID", "MIN_STEP", "ENDPOINTS",
           "FAMILIES", "Protocol3", "PROTOCOL3", "ALPHA", "CONFIDENCE", "endpoint"]

SEEDS = tuple(range(300, 320))
"""Fresh seeds, never used before this protocol (highway's exploratory runs: 0-9; CartPole's
studies: 0-49, 100-149, 200-249, 1000-1009)."""

METHODS = ("baseline", "coverage", "uniform")
"""The paper's two methods and the uniform-start control over the same box."""

COMPARISONS = (("coverage", "baseline"), ("coverage", "uniform"), ("uniform", "baseline"))
"""(treatment, control): the paper's claim; whether the RRT adds anything to uniform starts; and
whether spreading the starts alone does what the paper credits to coverage maximization."""

ENV, ENV_ID = "highway", "highway-fast-v0"
"""The registered env and its variant (``02_highway``'s default)."""

MIN_STEP = 10
"""T: states at this step of their episode or later are the agent's. About a random policy's
episode from highway-env's own starts (median 9, mean 11.8 steps over 200 episodes of
``highway-fast-v0``, reset seeds 10000-10199, actions from ``default_rng(12345)``), the same
rule as the second CartPole protocol's T."""

ENDPOINTS = (
    Endpoint("apc_balanced", "coverage", "APC, reference mode, balanced maps",
             "Does APC after the last batch rise when every batch is placed into maps fitted on "
             "the three methods' states in equal shares?", "percentage points"),
    Endpoint("agent_apc", "coverage", "agent coverage: per-batch APC of the states from step 10",
             "Does the paper's own measure rise when the states of the first 10 steps of every "
             "episode (where the start method placed the traffic) are left out?",
             "percentage points"),
    Endpoint("reward", "reward", "training return, last 100 episodes (the paper's metric)",
             "Is the mean training return of episodes 201-300 higher?", "return"),
    Endpoint("greedy_best", "reward", "best greedy checkpoint, re-evaluated on fresh episodes",
             "Is the best network a run produced better, judged on greedy episodes that did "
             "not choose it?", "return"),
    Endpoint("greedy_early", "reward", "greedy return, checkpoints of episodes 1-150",
             "Do the networks of the first half of training drive better from highway-env's "
             "own starts?", "return"),
    Endpoint("greedy_late", "reward", "greedy return, checkpoints of episodes 151-300",
             "Do the networks of the second half of training drive better from highway-env's "
             "own starts?", "return"),
)
"""Every primary endpoint; each is tested for every pair of `COMPARISONS`."""

FAMILIES = ("coverage", "reward")
"""Holm families: coverage (2 endpoints x 3 comparisons), reward (4 x 3)."""


def endpoint(key: str) -> Endpoint:
    """The endpoint named `key`, or a ValueError naming the known ones."""
    return find_endpoint(key, ENDPOINTS)


@dataclass(frozen=True)
class Protocol3:
    """The scale and the settings of every measure of the highway study."""

    seeds: tuple[int, ...] = SEEDS
    """Seeds per method (`SEEDS`)."""
    episodes: int = 300
    """Episodes per run (``02_highway``'s; the paper gives none for highway)."""
    k: int = 50
    """Episodes per APC batch (``02_highway``'s)."""
    states_per_batch: int = 2000
    """Visited states stored per batch and run, each with its episode step (50 highway episodes
    last at most 1500 policy steps: every state is kept)."""
    min_step: int = MIN_STEP
    """T of the agent APC (`MIN_STEP`)."""
    per_batch_fit_states: int = 2000
    """States of each per-batch t-SNE fit of the agent APC: all of the batch's from step T."""
    cell_size: float = 2.0
    """APC cell side in t-SNE units (the project's default)."""
    map_states: int = 6000
    """States of each balanced map: a third from each method's stored states (all seeds, all
    batches)."""
    map_seeds: tuple[int, ...] = (0, 1, 2)
    """Seeds of the balanced maps (the sample of pooled states and the t-SNE fit)."""
    eval_every: int = 50
    """Training episodes between greedy evaluations (from highway-env's own starts)."""
    selection_episodes: int = 5
    """Greedy episodes per evaluation that choose the best checkpoint."""
    fresh_episodes: int = 5
    """Further greedy episodes per evaluation that score every checkpoint."""
    last: int = 100
    """Episodes of the paper's reward metric (the last 100 of the run)."""
    early_episodes: int = 150
    """Checkpoints at this training episode or before are early, the others late."""
    permutations: int = 100_000
    """Sign patterns of the Monte Carlo sign-flip test."""
    resamples: int = 5000
    """Bootstrap resamples of every interval."""
    stat_seed: int = 0
    """Seed of the bootstrap and permutation draws."""

    def __post_init__(self) -> None:
        from replication.validation import check_int, check_positive

        for name in ("episodes", "k", "states_per_batch", "per_batch_fit_states", "map_states",
                     "eval_every", "selection_episodes", "fresh_episodes", "last",
                     "early_episodes", "permutations", "resamples"):
            check_int(getattr(self, name), name, minimum=1)
        check_int(self.min_step, "min_step", minimum=0)
        check_positive(self.cell_size, "cell_size")
        if len(self.seeds) < 2 or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be at least 2 distinct seeds, got {self.seeds}")
        if not self.map_seeds:
            raise ValueError("map_seeds must hold at least one seed")
        if not self.eval_every <= self.early_episodes < self.episodes:
            raise ValueError(f"early_episodes={self.early_episodes} must lie in [eval_every="
                             f"{self.eval_every}, episodes={self.episodes}): both halves need "
                             "a checkpoint")

    @property
    def confirmatory(self) -> bool:
        """Whether this is the protocol as fixed (`PROTOCOL3`): only then are its rows primary."""
        return self == PROTOCOL3

    def train_config(self, method: str) -> "TrainConfig":
        """The training config of `method`: highway's defaults (its DQN recipe and RRT step),
        every state stored with its step, greedy checkpoints every `eval_every` episodes."""
        from replication.experiment.config import TrainConfig

        return TrainConfig.default(ENV, method, env_id=ENV_ID, episodes=self.episodes, k=self.k,
                                   states_per_batch=self.states_per_batch,
                                   eval_every=self.eval_every,
                                   eval_episodes=self.selection_episodes + self.fresh_episodes,
                                   record_steps=True)

    def agent_apc(self) -> "CoverageConfig":
        """The per-batch APC pass of the states from step `min_step`."""
        from replication.experiment.config import CoverageConfig

        return CoverageConfig(cell_size=self.cell_size, modes=("per-batch",),
                              per_batch_fit_states=self.per_batch_fit_states,
                              embedding_seeds=(), min_step=self.min_step)

    def balanced_maps(self) -> list["CoverageConfig"]:
        """The APC passes of reference mode: one per map seed, each map pooling the three
        methods' stored states in equal shares."""
        from replication.experiment.config import CoverageConfig

        return [CoverageConfig(cell_size=self.cell_size, modes=("reference",),
                               reference="pooled", pooled_methods=METHODS,
                               reference_states=self.map_states, reference_seed=seed,
                               embedding_seeds=()) for seed in self.map_seeds]

    def scaled(self, **changes: object) -> "Protocol3":
        """This protocol at another scale (smoke tests): its rows are then not confirmatory."""
        return replace(self, **changes)


PROTOCOL3 = Protocol3()
"""The highway protocol as fixed before its runs."""
