"""The fifth study: the highway claim at highway-env's own training budget, with the power to see
a reward effect.

The highway study (`replication.studies.highway`, 20 seeds of 300 episodes, at most about 9,000
env steps) could see a coverage effect and no reward change under about 15 %. This one is fixed
in code, with its power table (`power_rows`, ``power.md``, from that study's per-seed values),
before any of its runs, on seeds never used before (`SEEDS`, 500-549), 50 runs per method of the
paper's two methods and the uniform-start control, each trained for highway-env's documented DQN
recipe's budget of 2 x 10^4 env steps (``model.learn(int(2e4))``; episodes as many as fit):

- **coverage**, three ways: the paper's own measure, per-batch APC of every stored state; APC
  under balanced maps (the three methods' states in equal shares, the mean over 3 map seeds);
  and the agent's per-batch APC of the states from step 10 of their episode;
- **reward**, three ways: the training return of the last 100 episodes (the paper's metric),
  the best greedy checkpoint re-evaluated on fresh episodes, and the greedy return from
  highway-env's own starts over the whole step budget (the area under the greedy curve on an
  env-step axis, divided by its length);
- **tests**: paired by seed, studentized bootstrap intervals, two-sided sign-flip p, Holm within
  each family; and the paper's "while simultaneously maximizing the cumulative reward" read as
  "reward not worse": a non-inferiority test of coverage vs baseline on every reward endpoint,
  margin `MARGIN` % of the baseline (Bonferroni over the three).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pandas as pd

from replication.analysis import stats
from replication.analysis.endpoints import greedy_auc_steps
from replication.analysis.stats import MIN_BOOTSTRAP_RUNS
from replication.envs.registry import NO_EPISODE_LIMIT
from replication.experiment.config import CoverageConfig, TrainConfig
import replication.studies.render as render
from replication.studies.registry import register_study
from replication.studies.spec import Endpoint, EvidenceFile, Measure, Parameter, Study
from replication.studies.values import (agent_apc, balanced_apc, balanced_frame, best_greedy,
                                        measure_all_states, measure_balanced, training_return)
from replication.validation import check_int, check_positive

__all__ = ["SEEDS", "METHODS", "COMPARISONS", "ENV", "ENV_ID", "BUDGET", "MARGIN", "ENDPOINTS",
           "Settings", "STUDY", "ANALOGUE", "power_rows", "power_markdown", "PROFILES"]

SEEDS = tuple(range(500, 550))
"""Fresh seeds, never used before this study (highway: 0-9 exploratory, 300-319 the highway
study; CartPole: 0-49, 100-149, 200-249, 400-449 and the tuning seeds 1000-1009)."""

METHODS = ("baseline", "coverage", "uniform")
"""The paper's two methods and the uniform-start control over the same box."""

COMPARISONS = (("coverage", "baseline"), ("coverage", "uniform"), ("uniform", "baseline"))
"""(treatment, control): the paper's claim; whether the RRT adds anything to uniform starts; and
whether spreading the starts alone does what the paper credits to coverage maximization."""

ENV, ENV_ID = "highway", "highway-fast-v0"
"""The registered env and its variant (the highway study's)."""

BUDGET = 20_000
"""Env steps per run: highway-env's documented DQN recipe trains ``model.learn(int(2e4))``."""

MARGIN = 10.0
"""The non-inferiority margin, percent of the baseline's mean: coverage maximization counts as
"not worse" on a reward endpoint when it is shown to lose at most 10 %."""


def _all_states(measured: Any, method: str) -> pd.Series:
    apc = 100 * measured.extra["all_states"][method]
    return apc.reindex(measured.seeds)


def _auc(measured: Any, method: str) -> pd.Series:
    return greedy_auc_steps(measured.runs[method].greedy, measured.settings.selection_episodes)


ENDPOINTS = (
    Endpoint("apc_per_batch", "coverage", "APC, per-batch t-SNE fits of every stored state "
             "(the paper's measure)",
             "Does the paper's own measure, APC of a t-SNE fit per batch of every stored state, "
             "rise by the end of the step budget?", "percentage points", value=_all_states),
    Endpoint("apc_balanced", "coverage", "APC, reference mode, balanced maps",
             "Does APC after the last batch rise when every batch is placed into maps fitted on "
             "the three methods' states in equal shares?", "percentage points", value=balanced_apc,
             pooled=True),
    Endpoint("agent_apc", "coverage", "agent coverage: per-batch APC of the states from step "
             "{min_step}",
             "Does the paper's own measure rise when the states of the first {min_step} steps of "
             "every episode (where the start method placed the traffic) are left out?",
             "percentage points", value=agent_apc),
    Endpoint("reward", "reward", "training return, last {last} episodes (the paper's metric)",
             "Is the mean training return of each run's last {last} episodes higher?", "return",
             value=training_return),
    Endpoint("greedy_best", "reward", "best greedy checkpoint, re-evaluated on fresh episodes",
             "Is the best network a run produced better, judged on greedy episodes that did "
             "not choose it?", "return", value=best_greedy),
    Endpoint("greedy_auc", "reward", "greedy return over the step budget (area under the curve "
             "on an env-step axis)",
             "Do the networks of the whole run drive better from highway-env's own starts, "
             "each checkpoint weighed by the env steps it stands for?", "return", value=_auc),
)
"""Every primary endpoint; each is tested for every pair of `COMPARISONS`."""


@dataclass(frozen=True)
class Settings:
    """The scale and the settings of every measure of the fifth study."""

    seeds: tuple[int, ...] = SEEDS
    """Seeds per method (`SEEDS`)."""
    env_steps: int = BUDGET
    """Env steps per run (`BUDGET`)."""
    k_steps: int = 2000
    """Env steps per stored batch: 10 batches per run, each method storing as many states per
    env step however short its episodes."""
    states_per_batch: int = 2000
    """Visited states stored per batch and run, each with its episode step (every state)."""
    min_step: int = 10
    """T of the agent APC (the highway study's)."""
    per_batch_fit_states: int = 2000
    """States of each per-batch t-SNE fit (every stored state of the batch)."""
    cell_size: float = 2.0
    """APC cell side in t-SNE units (the project's default)."""
    map_states: int = 6000
    """States of each balanced map: a third from each method's stored states."""
    map_seeds: tuple[int, ...] = (0, 1, 2)
    """Seeds of the balanced maps (the sample of pooled states and the t-SNE fit)."""
    eval_every_steps: int = 2000
    """Env steps between greedy checkpoints (10 per run, and one at the end)."""
    selection_episodes: int = 5
    """Greedy episodes per checkpoint that choose the best one."""
    fresh_episodes: int = 5
    """Further greedy episodes per checkpoint that score every checkpoint."""
    last: int = 100
    """Episodes of the paper's reward metric (the last 100 of the run)."""
    permutations: int = 100_000
    """Sign patterns of the Monte Carlo sign-flip test."""
    resamples: int = 5000
    """Bootstrap resamples of every interval."""
    stat_seed: int = 0
    """Seed of the bootstrap and permutation draws."""

    def __post_init__(self) -> None:
        for name in ("env_steps", "k_steps", "states_per_batch", "per_batch_fit_states",
                     "map_states", "eval_every_steps", "selection_episodes", "fresh_episodes",
                     "last", "permutations", "resamples"):
            check_int(getattr(self, name), name, minimum=1)
        check_int(self.min_step, "min_step", minimum=0)
        check_positive(self.cell_size, "cell_size")
        if len(self.seeds) < 2 or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be at least 2 distinct seeds, got {self.seeds}")
        if not self.map_seeds:
            raise ValueError("map_seeds must hold at least one seed")
        if self.k_steps > self.env_steps:
            raise ValueError(f"k_steps={self.k_steps} exceeds env_steps={self.env_steps}: no "
                             "batch would be stored")

    def train_config(self, method: str) -> TrainConfig:
        """highway's defaults (its DQN recipe and RRT step) on a step budget, every state stored
        with its step, greedy checkpoints every `eval_every_steps` env steps."""
        return TrainConfig.default(ENV, method, env_id=ENV_ID, episodes=NO_EPISODE_LIMIT,
                                   env_steps=self.env_steps, k_steps=self.k_steps,
                                   states_per_batch=self.states_per_batch, eval_every=0,
                                   eval_every_steps=self.eval_every_steps,
                                   eval_episodes=self.selection_episodes + self.fresh_episodes,
                                   record_steps=True)

    def coverage(self) -> CoverageConfig:
        """The per-batch APC pass of the states from step `min_step` (the agent's)."""
        return CoverageConfig(cell_size=self.cell_size, modes=("per-batch",),
                              per_batch_fit_states=self.per_batch_fit_states,
                              embedding_seeds=(), min_step=self.min_step)

    def all_states(self) -> CoverageConfig:
        """The per-batch APC pass of every stored state (the paper's measure)."""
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


def _how(rows: list, evidence: Any) -> str:
    first, s, study = rows[0], evidence.settings, evidence.study
    return (f"Each row: {first.seeds} seeds per method ({study.seeds_text(s)}, never used "
            f"before), paired by seed, {study.env}, {study.learner}, {s.env_steps} env steps "
            "per run. Intervals: paired studentized bootstrap over seeds "
            "(`benchmarks/intervals_result.md`: the interval that holds its level at 20 and 50 "
            f"seeds). p: two-sided sign-flip permutation test ({first.test}), Holm-adjusted "
            f"within each family ({sum(r.family == 'coverage' for r in rows)} coverage rows, "
            f"{sum(r.family == 'reward' for r in rows)} reward rows). The balanced-map rows "
            "average each seed's APC over the maps. The paper reports no number for highway-env "
            "(one run, its Figure 4), so the paper column is empty and the verdict is the sign; "
            "the non-inferiority tests below read its reward sentence as \"not worse\".")


def _plain(rows: list, tests: list, evidence: Any) -> str:
    row = {(r.endpoint, r.method, r.control): r for r in rows}
    claim = ("coverage", "baseline")
    coverage = [row[k, *claim] for k in ("apc_per_batch", "apc_balanced", "agent_apc")]
    names = {r.endpoint: render.name_of(r.endpoint, evidence).split(" (")[0] for r in coverage}
    up = [r for r in coverage if r.sign == render.REPLICATES]
    text = (f"At {evidence.settings.env_steps} env steps per run (highway-env's own budget: "
            f"{BUDGET}), coverage maximization against the env's own starts: "
            + "; ".join(f"{names[r.endpoint]}: {render.said(r)}" for r in coverage) + ". ")
    paper = row["apc_per_batch", *claim]
    text += ("On the paper's own measure the coverage claim "
             + ("holds." if paper.sign == render.REPLICATES else "does not hold.")
             + f" It holds on {len(up)} of the {len(coverage)} coverage measures.")
    if not any(row[k, "coverage", "uniform"].sign == render.REPLICATES
               for k in ("apc_per_batch", "apc_balanced", "agent_apc")):
        text += " Over uniform starts in the same box, the RRT adds no coverage we could show."
    reward = [row[k, *claim] for k in ("reward", "greedy_best", "greedy_auc")]
    text += " Reward — " + "; ".join(
        f"{render.name_of(r.endpoint, evidence).split(' (')[0]}: {render.said(r)}"
        for r in reward) + "."
    margin = [t for t in tests if t.kind == "non-inferiority"]
    shown = [t for t in margin if t.shown]
    text += (f" Not worse than the env's own starts by more than {MARGIN:g} % (non-inferiority): "
             f"shown on {len(shown)} of {len(margin)} reward endpoints"
             + (" (" + "; ".join(f"{t.endpoint} at least {t.low:+.1f} %" for t in margin) + ")."
                if margin else "."))
    return text + "\n"


ANALOGUE = {"apc_per_batch": "agent_apc", "apc_balanced": "apc_balanced",
            "agent_apc": "agent_apc", "reward": "reward", "greedy_best": "greedy_best",
            "greedy_auc": "greedy_mean"}
"""The highway study's per-seed column whose spread stands in for each endpoint in the power
table written before the runs (``greedy_mean``: the mean of its early and late greedy halves;
the per-batch APC of every state was not measured there, its agent APC is the nearest)."""

POWER = 0.8
"""The probability of detecting the effect the power table gives."""


def power_rows(highway_study: pd.DataFrame, n: int, alpha: float = 0.05) -> list[dict]:
    """One row per endpoint and comparison: the highway study's stand-in (`ANALOGUE`), its control
    mean, the sd of its paired differences, the minimum detectable effect at `n` seeds at Holm's
    strictest level of its family (in the endpoint's unit and in percent of the control mean),
    the seeds that would detect 10 % of the control mean, and for the reward endpoints of the
    paper's comparison the power of the non-inferiority test (margin `MARGIN` %, true increase
    0, one-sided alpha / 3)."""
    frame = highway_study.assign(greedy_mean=(highway_study["greedy_early"]
                                              + highway_study["greedy_late"]) / 2)
    size = {f: sum(e.family == f for e in ENDPOINTS) * len(COMPARISONS)
            for f in ("coverage", "reward")}
    tests = sum(e.family == "reward" for e in ENDPOINTS)
    rows = []
    for e in ENDPOINTS:
        column, level = ANALOGUE[e.key], alpha / size[e.family]
        for treatment, control in COMPARISONS:
            t, c = (frame[frame["method"] == m].set_index("seed")[column]
                    for m in (treatment, control))
            sd = float((t - c.reindex(t.index)).dropna().std(ddof=1))
            mean = abs(float(c.mean()))
            mde = stats.minimum_detectable_effect(sd, n, level, POWER)
            paper = e.family == "reward" and (treatment, control) == ("coverage", "baseline")
            rows.append({"endpoint": e.key, "comparison": f"{treatment} vs {control}",
                         "stand-in": column, "control mean": float(c.mean()),
                         "sd of differences": sd, "alpha": level, "seeds": n,
                         "detectable": mde, "detectable %": 100 * mde / mean,
                         "seeds for 10 %": stats.seeds_for_effect(sd, 0.1 * mean, level, POWER),
                         "non-inferiority power": (stats.non_inferiority_power(
                             sd, MARGIN / 100 * mean, n, alpha / tests) if paper else None),
                         "family size": size[e.family]})
    return rows


def power_markdown(rows: list[dict], source: str) -> str:
    """The power table with what it assumes, and whether the reward target is reached."""
    lines = ["| endpoint | comparison | highway-study stand-in | sd of paired differences | level "
             "(Holm's strictest) | detectable effect (80 % power) | seeds to detect 10 % | "
             f"non-inferiority power (margin {MARGIN:g} %) |", "|" + "---|" * 8]
    for r in rows:
        ni = "—" if r["non-inferiority power"] is None else f"{r['non-inferiority power']:.2f}"
        lines.append(f"| {r['endpoint']} | {r['comparison']} | {r['stand-in']} | "
                     f"{r['sd of differences']:.3g} | {r['alpha']:.4f} | {r['detectable']:.3g} "
                     f"({r['detectable %']:.1f} % of the control's mean {r['control mean']:.3g})"
                     f" | {r['seeds for 10 %']} | {ni} |")
    reward = [r for r in rows if r["endpoint"] in ("reward", "greedy_best", "greedy_auc")]
    worst = max(reward, key=lambda r: r["detectable %"])
    met = all(r["detectable %"] <= 10 for r in reward)
    verdict = (f"The target, at most 10 % on every reward endpoint, is met at n = "
               f"{rows[0]['seeds']}." if met else
               f"The target, at most 10 % on every reward endpoint, is not met at n = "
               f"{rows[0]['seeds']}: the largest, {worst['endpoint']} {worst['comparison']}, is "
               f"{worst['detectable %']:.1f} %; {max(r['seeds for 10 %'] for r in reward)} seeds "
               "per method would reach it on every reward row.")
    sizes = ", ".join(f"{f} {next(r['family size'] for r in rows if r['endpoint'] == e.key)}"
                      for f, e in {e.family: e for e in ENDPOINTS}.items())
    return ("\n".join(lines) + f"\n\nAt n = {rows[0]['seeds']} seeds per method, paired, "
            "two-sided, t approximation (`replication.analysis.stats.minimum_detectable_effect`; "
            "`seeds_for_effect`; `non_inferiority_power`: true increase 0, one-sided at alpha / 3); "
            "level: alpha / m, the level Holm's smallest p must pass in a family of m rows "
            f"({sizes}). sd: the highway study's per-seed differences ({source}: 20 seeds of 300 "
            "episodes, about 9,000 env steps per run), planning numbers for runs of "
            f"{BUDGET} env steps. {verdict}\n")


PROFILES = {"reward": "training return, last 100 episodes",
            "greedy_best": "best checkpoint, fresh greedy return",
            "greedy_auc": "greedy return over the step budget"}
"""The reward endpoints whose performance profiles the notebook draws, with their axis labels."""


STUDY = register_study(Study(
    name="highway_budget",
    title="the highway study at highway-env's own budget",
    question="At highway-env's own training budget of 2 x 10^4 env steps and 50 seeds, does "
             "coverage maximization raise coverage, and is the reward not worse?",
    seeds=SEEDS, methods=METHODS, comparisons=COMPARISONS,
    families={"coverage": "highway: coverage up", "reward": "highway: reward up"},
    endpoints=ENDPOINTS, settings=Settings(), learner="highway-env's DQN recipe", env=ENV_ID,
    how=_how, plain=_plain,
    measures=(Measure("all_states", measure_all_states),
              Measure("balanced", measure_balanced, sample=False)),
    evidence=(EvidenceFile("balanced", balanced_frame),),
    interval="studentized",
    non_inferiority={"reward": MARGIN, "greedy_best": MARGIN, "greedy_auc": MARGIN},
    notebook="09_highway_budget", inputs=("highway",),
    parameters=(
        Parameter("runs", quick=10, tiny=10, minimum=MIN_BOOTSTRAP_RUNS, maximum=len(SEEDS),
                  why="the intervals need 10 seeds; the study has 50 fresh ones"),
        Parameter("env_steps", quick=600, tiny=100, minimum="k_steps",
                  why="a run needs one batch of k_steps env steps"),
        Parameter("k_steps", quick=200, tiny=50, minimum=41,
                  why="a batch must outlast highway's longest episode (40 steps)"),
        Parameter("states_per_batch", quick=200, tiny=100, minimum=50),
        Parameter("min_step", quick=5, tiny=2, minimum=0),
        Parameter("per_batch_fit_states", quick=100, tiny=30, minimum=10),
        Parameter("map_states", quick=300, tiny=60, minimum=30,
                  why="a third per method: at least 10 states, a t-SNE fit's least"),
        Parameter("map_seeds", quick=1, tiny=1, minimum=1),
        Parameter("eval_every_steps", quick=200, tiny=40, minimum=1, maximum="env_steps",
                  why="a checkpoint must fall inside the budget (at its smallest, k_steps' 41)"),
        Parameter("selection_episodes", quick=2, tiny=1, minimum=1),
        Parameter("fresh_episodes", quick=2, tiny=1, minimum=1),
        Parameter("last", quick=10, tiny=2, minimum=1),
        Parameter("workers", tiny=1),
        Parameter("chunk_size", minimum=0),
        Parameter("permutations", quick=2000, tiny=500, minimum=1),
        Parameter("resamples", quick=500, tiny=200, minimum=1),
    ),
))
"""The fifth study as fixed before its runs."""
