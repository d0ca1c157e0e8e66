"""The third study: the paper's highway-env claim (its Figure 4 a, b).

The paper shows one highway-env run with and without coverage maximization and says the method
"is able to increase the coverage while simultaneously maximizing the cumulative reward per
episode". It gives no number, so this study tests the two directions the sentence claims:
coverage up, reward not down (here: up, two-sided). Fixed in code before any of its runs (the
commit that added this study precedes the one that added its results), on seeds never used
before (`SEEDS`, 300-319; ``02_highway``'s exploratory runs use 0-9).

- **Methods**: the paper's two and the uniform-start control over the same box, the three
  comparisons of the second CartPole study (`COMPARISONS`).
- **Env and learner**: ``highway-fast-v0`` (``02_highway``'s default, highway-env's own faster
  variant) and ``02_highway``'s DQN, highway-env's documented stable-baselines3 recipe (the
  registry's defaults, `replication.envs.registry`); 300 episodes per run, ``02_highway``'s scale.
- **Coverage** two ways: the paper's APC in reference mode under balanced maps (each map pools
  the three methods' stored states in equal shares, so no method's region is favoured by
  construction; the per-seed value is the mean over `Settings.map_seeds` maps), and coverage
  by the agent after the start: the paper's per-batch APC of the states at step `MIN_STEP` of
  their episode or later (as the second CartPole study counts it).
- **Reward** four ways: the training return of the last 100 episodes (the paper's metric), the
  best greedy checkpoint re-evaluated on fresh episodes, and the fresh greedy return early
  (checkpoints of the first half of training) and late (the second half).

Every row is tested by a paired sign-flip test, Holm-adjusted within its family. With no number
in the paper, a verdict is about the sign only; what the intervals exclude is stated beside each
row.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pandas as pd

from replication.analysis.endpoints import greedy_halves
from replication.analysis.stats import MIN_BOOTSTRAP_RUNS
from replication.experiment.config import CoverageConfig, TrainConfig
import replication.studies.render as render
from replication.studies.registry import register_study
from replication.studies.spec import Endpoint, EvidenceFile, Measure, Parameter, Study
from replication.studies.values import (agent_apc, balanced_apc, balanced_frame, best_greedy,
                                        measure_all_states, measure_balanced, training_return)
from replication.validation import check_int, check_positive

__all__ = ["SEEDS", "METHODS", "COMPARISONS", "ENV", "ENV_ID", "MIN_STEP", "ENDPOINTS",
           "Settings", "STUDY", "PROFILES"]

SEEDS = tuple(range(300, 320))
"""Fresh seeds, never used before this study (highway's exploratory runs: 0-9; CartPole's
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
rule as the second CartPole study's T."""


def _half(column: str):
    def value(measured: Any, method: str) -> pd.Series:
        s = measured.settings
        return greedy_halves(measured.runs[method].greedy, s.selection_episodes,
                             s.early_episodes)[column]
    return value


ENDPOINTS = (
    Endpoint("apc_balanced", "coverage", "APC, reference mode, balanced maps",
             "Does APC after the last batch rise when every batch is placed into maps fitted on "
             "the three methods' states in equal shares?", "percentage points",
             value=balanced_apc, pooled=True),
    Endpoint("agent_apc", "coverage", "agent coverage: per-batch APC of the states from step "
             "{min_step}",
             "Does the paper's own measure rise when the states of the first {min_step} steps of "
             "every episode (where the start method placed the traffic) are left out?",
             "percentage points", value=agent_apc),
    Endpoint("reward", "reward", "training return, last {last} episodes (the paper's metric)",
             "Is the mean training return of episodes {last_window} higher?", "return",
             value=training_return),
    Endpoint("greedy_best", "reward", "best greedy checkpoint, re-evaluated on fresh episodes",
             "Is the best network a run produced better, judged on greedy episodes that did "
             "not choose it?", "return", value=best_greedy),
    Endpoint("greedy_early", "reward", "greedy return, checkpoints of episodes {early_window}",
             "Do the networks of the first half of training drive better from highway-env's "
             "own starts?", "return", value=_half("greedy_early")),
    Endpoint("greedy_late", "reward", "greedy return, checkpoints of episodes {late_window}",
             "Do the networks of the second half of training drive better from highway-env's "
             "own starts?", "return", value=_half("greedy_late")),
)
"""Every primary endpoint; each is tested for every pair of `COMPARISONS`."""


@dataclass(frozen=True)
class Settings:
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

    def train_config(self, method: str) -> TrainConfig:
        """The training config of `method`: highway's defaults (its DQN recipe and RRT step),
        every state stored with its step, greedy checkpoints every `eval_every` episodes."""
        return TrainConfig.default(ENV, method, env_id=ENV_ID, episodes=self.episodes, k=self.k,
                                   states_per_batch=self.states_per_batch,
                                   eval_every=self.eval_every,
                                   eval_episodes=self.selection_episodes + self.fresh_episodes,
                                   record_steps=True)

    def coverage(self) -> CoverageConfig:
        """The per-batch APC pass of the states from step `min_step`."""
        return CoverageConfig(cell_size=self.cell_size, modes=("per-batch",),
                              per_batch_fit_states=self.per_batch_fit_states,
                              embedding_seeds=(), min_step=self.min_step)

    def all_states(self) -> CoverageConfig:
        """The paper's own measure: per-batch APC of every stored state (a secondary row)."""
        return CoverageConfig(cell_size=self.cell_size, modes=("per-batch",),
                              per_batch_fit_states=self.per_batch_fit_states,
                              embedding_seeds=())

    def balanced_maps(self) -> list[CoverageConfig]:
        """The APC passes of reference mode: one per map seed, each map pooling the three
        methods' stored states in equal shares."""
        return [CoverageConfig(cell_size=self.cell_size, modes=("reference",),
                               reference="pooled", pooled_methods=METHODS,
                               reference_states=self.map_states, reference_seed=seed,
                               embedding_seeds=()) for seed in self.map_seeds]


def _all_states_frame(measured: Any, per_seed: dict) -> pd.DataFrame:
    return pd.concat({m: (100 * apc).rename("apc") for m, apc in
                      measured.extra["all_states"].items()},
                     names=["method", "seed"]).reset_index()


SECONDARY = ("added after the study's results, at the fourth study's issue: the paper's own "
             "measure, per-batch APC of every stored state, which the study as declared left "
             "out; computed from the same runs' stored states")
"""Why the secondary row exists (not part of the study as declared, so exploratory)."""


def secondary_markdown(frame: pd.DataFrame, settings: Any) -> str:
    """The paper's own measure for every comparison, as the study's rows are computed but
    unadjusted and outside its families."""
    from replication.analysis import stats

    lines = ["| endpoint | comparison | increase [95 % CI] | difference [95 % CI] | p "
             "(unadjusted) |", "|" + "---|" * 5]
    per = {m: g.set_index("seed").sort_index()["apc"].to_numpy() for m, g in
           frame.groupby("method")}
    for treatment, control in COMPARISONS:
        t, c = per[treatment], per[control]
        r = stats.paired_bootstrap(t, c, "percent", resamples=settings.resamples,
                                   seed=settings.stat_seed)
        d = stats.paired_bootstrap(t, c, "difference", resamples=settings.resamples,
                                   seed=settings.stat_seed)
        p = stats.sign_flip_test(t - c, settings.permutations, settings.stat_seed)["p"]
        lines.append(f"| APC, per-batch t-SNE fits of every stored state (the paper's measure) | "
                     f"{treatment} vs {control} | {r['estimate']:+.1f} % [{r['low']:+.1f}, "
                     f"{r['high']:+.1f}] | {d['estimate']:+.2f} pp [{d['low']:+.2f}, "
                     f"{d['high']:+.2f}] | {render.p_cell(p)} |")
    return ("\n".join(lines) + f"\n\nSecondary and exploratory: {SECONDARY}. Intervals: paired "
            "percentile bootstrap over seeds (the study's); p: sign-flip, not in a Holm family.\n")


def _texts(rows: list, equivalence: list, evidence: Any) -> dict[str, str]:
    frame = evidence.frames.get("all_states")
    return {} if frame is None else {"secondary": secondary_markdown(frame, evidence.settings)}


def _how(rows: list, evidence: Any) -> str:
    first, s, study = rows[0], evidence.settings, evidence.study
    return (f"Each row: {first.seeds} seeds per method ({study.seeds_text(s)}, never used "
            f"before), paired by seed, {study.env}, {study.learner}. Intervals: paired "
            f"percentile bootstrap over seeds. p: two-sided sign-flip permutation test "
            f"({first.test}), Holm-adjusted within each family "
            f"({sum(r.family == 'coverage' for r in rows)} coverage rows, "
            f"{sum(r.family == 'reward' for r in rows)} reward rows). The balanced-map rows "
            "average each seed's APC over the maps. The paper reports no number for highway-env "
            "(one run, its Figure 4), so the paper column is empty and the verdict is the sign.")


def _plain(rows: list, equivalence: list, evidence: Any) -> str:
    row = {(r.endpoint, r.method, r.control): r for r in rows}
    balanced, agent = (row[k, "coverage", "baseline"] for k in ("apc_balanced", "agent_apc"))
    up = [r for r in (balanced, agent) if r.sign == render.REPLICATES]
    text = (f"On highway-env we compare coverage maximization with the env's own starts. "
            f"APC under balanced maps: {render.said(balanced)}; the agent's APC from step "
            f"{evidence.settings.min_step}: {render.said(agent)}. ")
    text += ("The paper's coverage claim holds here on both measures." if len(up) == 2 else
             "The coverage claim holds on one of these two measures (neither is the paper's "
             "own per-batch APC of every stored state)." if up else
             "The paper's coverage claim is not supported on either measure.")
    if not any(row[k, "coverage", "uniform"].sign == render.REPLICATES
               for k in ("apc_balanced", "agent_apc")):
        text += " Over uniform starts in the same box, the RRT adds no coverage we could show."
    reward = [row[k, "coverage", "baseline"]
              for k in ("reward", "greedy_best", "greedy_early", "greedy_late")]
    listed = "; ".join(f"{render.name_of(r.endpoint, evidence)}: {render.said(r)}" for r in reward)
    return text + f" Reward — {listed}.\n"


PROFILES = {"reward": "training return, last 100 episodes",
            "greedy_best": "best checkpoint, fresh greedy return",
            "greedy_late": "fresh greedy return, second half"}
"""The reward endpoints whose performance profiles the notebook draws, with their axis labels."""


STUDY = register_study(Study(
    name="highway",
    title="the highway study",
    question="On highway-env, does coverage maximization raise coverage while the reward rises, "
             "as the paper's Figure 4 says?",
    seeds=SEEDS, methods=METHODS, comparisons=COMPARISONS,
    families={"coverage": "highway: coverage up", "reward": "highway: reward up"},
    endpoints=ENDPOINTS, settings=Settings(), learner="highway-env's DQN recipe", env=ENV_ID,
    how=_how, plain=_plain, texts=_texts,
    measures=(Measure("balanced", measure_balanced, sample=False),
              Measure("all_states", measure_all_states, sample=False)),
    evidence=(EvidenceFile("balanced", balanced_frame),
              EvidenceFile("all_states", _all_states_frame, lambda frame, _: frame,
                           added_after=SECONDARY)),
    notebook="07_highway_verdict",
    parameters=(
        Parameter("runs", quick=10, tiny=10, minimum=MIN_BOOTSTRAP_RUNS, maximum=len(SEEDS),
                  why="the intervals need 10 seeds; the study has 20 fresh ones"),
        Parameter("episodes", quick=30, tiny=4,
                  minimum=lambda p: max(p["k"], p["early_episodes"] + 1, p["last"]),
                  why="a run needs one batch of k episodes, a late checkpoint and the last "
                      "episodes of the reward metric"),
        Parameter("k", quick=10, tiny=2, minimum=1),
        Parameter("states_per_batch", quick=300, tiny=100, minimum=50),
        Parameter("min_step", quick=5, tiny=2, minimum=0),
        Parameter("per_batch_fit_states", quick=100, tiny=30, minimum=10),
        Parameter("map_states", quick=300, tiny=60, minimum=30,
                  why="a third per method: at least 10 states, a t-SNE fit's least"),
        Parameter("map_seeds", quick=1, tiny=1, minimum=1),
        Parameter("eval_every", quick=10, tiny=2, minimum=1, maximum="early_episodes"),
        Parameter("selection_episodes", quick=2, tiny=1, minimum=1),
        Parameter("fresh_episodes", quick=2, tiny=1, minimum=1),
        Parameter("early_episodes", quick=15, tiny=2, minimum="eval_every",
                  why="the early half needs a checkpoint"),
        Parameter("last", quick=10, tiny=2, minimum=1, maximum="episodes"),
        Parameter("workers", tiny=1),
        Parameter("permutations", quick=2000, tiny=500, minimum=1),
        Parameter("resamples", quick=500, tiny=200, minimum=1),
    ),
))
"""The highway study as fixed before its runs."""
