"""The second study: the questions the first one (`replication.studies.cartpole`) left open.

Fixed in code before any of its runs (the commit that added this study precedes the one that
added its results), on seeds never used before (`SEEDS`, 200-249). It asks:

1. **Coverage by the agent, not by where episodes start.** The first study's measures count
   every stored state, start states included, on a lattice standardized by the default starts'
   spread; so they count mostly where the RRT put the starts. Here only states at step `T` of
   their episode or later count (`Settings.min_step`), on a lattice scaled by CartPole's
   termination bounds (`Settings.lattice_cell`), in the raw state space and as the paper's
   per-batch APC.
2. **The reward claim under a learner chosen for stability**: the learner chosen before these
   runs by the exploratory learner search of ``03_learners`` (`LEARNER`, `LEARNER_RULE`).
3. **Three comparisons** (`COMPARISONS`), and "the RRT adds nothing over uniform starts" as a
   tested statement: an equivalence test with margins fixed here (`EQUIVALENCE_MARGIN`).
4. **Sensitivity** of the paper's per-batch APC to what the paper leaves unspecified
   (`SENSITIVITY`): perplexity, t-SNE iterations and cell size, each varied alone.
5. **Power** before the runs: the smallest effect each endpoint can detect at n = 50 after Holm,
   from the first study's per-seed variances (`power_rows`, ``power.md``, written in the same
   commit as this study).

Every primary row is tested by a paired sign-flip test, Holm-adjusted within its family; the
sensitivity rows and the field's descriptive statistics (IQM, probability of improvement,
performance profiles) are exploratory.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from replication.analysis import stats
from replication.analysis.endpoints import final_greedy
from replication.analysis.report import PAPER_CARTPOLE as PAPER
from replication.analysis.stats import MIN_BOOTSTRAP_RUNS
from replication.dqn import DQNConfig
from replication.experiment.config import CoverageConfig, TrainConfig
from replication.experiment.measure import setting_sensitivity
import replication.studies.render as render
from replication.studies.measures import TERMINATION_BOUNDS, agent_lattice, cartpole_lattice_unit
from replication.studies.registry import register_study
from replication.studies.spec import Endpoint, EvidenceFile, Measure, Parameter, Study
from replication.studies.values import agent_apc, best_greedy, training_return
from replication.validation import check_int, check_positive

__all__ = ["SEEDS", "METHODS", "COMPARISONS", "LEARNER", "LEARNER_RULE", "ENDPOINTS",
           "EQUIVALENCE", "EQUIVALENCE_MARGIN", "SENSITIVITY", "Setting", "TERMINATION_BOUNDS",
           "ANALOGUE", "Settings", "STUDY", "sensitivity_rows", "lattice_rows", "power_rows",
           "power_markdown", "sensitivity_markdown", "PROFILES"]

SEEDS = tuple(range(200, 250))
"""Fresh seeds, never used before this study (the first study: 100-149; exploratory: 0-49,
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
                "figures/learners_forest.json ('stable') before this study")
"""How `LEARNER` was chosen: from exploratory seeds only, before any run of this study."""


def _lattice(measured: Any, method: str) -> pd.Series:
    return measured.extra["lattice"][method][1.0]


def _final(measured: Any, method: str) -> pd.Series:
    return final_greedy(measured.runs[method].greedy, measured.settings.selection_episodes)


ENDPOINTS = (
    Endpoint("agent_lattice", "coverage",
             "agent coverage: occupied cells of the termination-bound lattice, states from step "
             "{min_step}",
             "Do the agents reach more of the state space after the start, counted on a fixed "
             "lattice in the raw state space?", "cells", value=_lattice),
    Endpoint("agent_apc", "coverage",
             "agent coverage: per-batch APC of the states from step {min_step}",
             "Does the paper's own measure rise when the states of the first {min_step} steps of "
             "every episode (where the start method placed the system) are left out?",
             "percentage points", value=agent_apc),
    Endpoint("reward", "reward", "training return, last {last} episodes (the paper's metric)",
             "Under the learner chosen for stability, is the mean training return of episodes "
             "{last_window} higher?", "return", value=training_return, paper=PAPER["reward"]),
    Endpoint("greedy_best", "reward", "best greedy checkpoint, re-evaluated on fresh episodes",
             "Is the best network a run produced better, judged on greedy episodes that did "
             "not choose it?", "return", value=best_greedy),
    Endpoint("greedy_final", "reward", "greedy return of the final network, fresh episodes",
             "Is the network a run ends with better, from the env's default starts?", "return",
             value=_final),
)
"""Every primary endpoint; each is tested for every pair of `COMPARISONS`."""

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
    """States per fit (the first study's 2000: every stored state of the batch)."""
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


@dataclass(frozen=True)
class Settings:
    """The scale and the settings of every measure of the second study."""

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
    study's units: `lattice_velocity_sd` default-start random-policy standard deviations."""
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

    def train_config(self, method: str) -> TrainConfig:
        """The training config of `method`: `LEARNER`, every state stored with its step."""
        return TrainConfig(method=method, episodes=self.episodes, k=self.k,
                           states_per_batch=self.states_per_batch, eval_every=self.eval_every,
                           eval_episodes=self.selection_episodes + self.fresh_episodes,
                           record_steps=True, dqn=DQNConfig(double_q=True))

    def coverage(self) -> CoverageConfig:
        """The per-batch APC pass of the states from step `min_step`."""
        return CoverageConfig(cell_size=self.cell_size, modes=("per-batch",),
                              per_batch_fit_states=self.per_batch_fit_states,
                              embedding_seeds=(), min_step=self.min_step)

    def lattice_unit(self) -> np.ndarray:
        """The primary lattice cell per CartPole state component (x, x', theta, theta'): a
        fraction of the termination bound for position and angle, random-policy sd for the
        velocities."""
        return cartpole_lattice_unit(self.lattice_cell, self.lattice_velocity_sd,
                                     self.lattice_states)


def _measure_lattice(measured: Any, root: Any, workers: Any, progress: bool) -> dict:
    unit, s = measured.settings.lattice_unit(), measured.settings
    return {m: agent_lattice(t.states, unit, s.min_step) for m, t in measured.runs.items()}


def _measure_sensitivity(measured: Any, root: Any, workers: Any, progress: bool) -> pd.DataFrame:
    paired = {m: measured.configs[m] for m in ("coverage", "baseline")}
    return setting_sensitivity(root, paired, measured.seeds[:measured.settings.sensitivity_seeds],
                               SENSITIVITY, workers=workers, progress=progress)


def _lattice_frame(measured: Any, per_seed: dict) -> pd.DataFrame:
    return pd.concat({m: f.stack().rename("cells") for m, f in measured.extra["lattice"].items()},
                     names=["method", "seed", "factor"]).reset_index()


def _how(rows: list, evidence: Any) -> str:
    first, s, study = rows[0], evidence.settings, evidence.study
    return (f"Each row: {first.seeds} seeds per method ({study.seeds_text(s)}, never used "
            f"before), paired by seed, {study.learner}. Intervals: paired percentile bootstrap "
            f"over seeds. p: two-sided sign-flip permutation test ({first.test}), Holm-adjusted "
            f"within each family ({sum(r.family == 'coverage' for r in rows)} agent-coverage "
            f"rows, {sum(r.family == 'reward' for r in rows)} reward rows). Agent coverage counts "
            f"only the stored states at step {s.min_step} of their episode or later.")


def _plain(rows: list, equivalence: list, evidence: Any) -> str:
    row = {(r.endpoint, r.method, r.control): r for r in rows}
    late, learner = evidence.settings.min_step, evidence.study.learner
    lattice, apc = (row[k, "coverage", "baseline"] for k in ("agent_lattice", "agent_apc"))
    beats = all(r.sign == render.REPLICATES for r in (lattice, apc))
    text = (f"Counting only the states the agent reached from step {late} of its episodes on, "
            f"coverage maximization {'beats' if beats else 'against'} the env's own starts: "
            f"lattice cells {render.said(lattice)}, per-batch APC {render.said(apc)}.")
    names = {e.key: render.name_of(e.key, evidence).split(": ", 1)[-1].split(",")[0]
             for e in ENDPOINTS}
    bounds = ", ".join(f"{render.equivalence_bound(r)} on {names[r.endpoint]}"
                       for r in equivalence if r.kind == "equivalence")
    shown = [names[r.endpoint] for r in equivalence if r.shown]
    if not any(row[k, "coverage", "uniform"].sign == render.REPLICATES
               for k in ("agent_lattice", "agent_apc")):
        text += (" Over uniform starts in the same box the RRT adds no coverage we could "
                 f"show, and at most {bounds} (the upper ends of the equivalence intervals)")
    else:
        text += f" Over uniform starts, coverage maximization adds at most {bounds}"
    text += (f"; equivalence within half the paper's effect is shown on {len(shown)} of "
             f"{len(equivalence)} endpoints" + (f" ({'; '.join(shown)})." if shown else "."))
    reward = row["reward", "coverage", "baseline"]
    text += (f" Under {learner} the +{PAPER['reward']:.1f} % reward claim does not replicate "
             f"on the paper's metric: {render.said(reward)}." if reward.sign != render.REPLICATES
             else f" Under {learner} the paper's reward metric is {render.said(reward)}.")
    return text + "\n"


def sensitivity_rows(sensitivity: pd.DataFrame, settings: Settings) -> list[dict]:
    """Exploratory: coverage vs baseline, per-batch APC of every stored state at the last batch,
    under each setting and cell side; with the sign and where the paper's +19.5 % lies."""
    out = []
    for (label, cell), g in sensitivity.groupby(["setting", "cell_size"], sort=False):
        t, c = (g[g["method"] == m].set_index("seed")["apc"].sort_index().to_numpy() * 100
                for m in ("coverage", "baseline"))
        r = stats.paired_bootstrap(t, c, "percent", resamples=settings.resamples,
                                   seed=settings.stat_seed)
        p = stats.sign_flip_test(t - c, settings.permutations, settings.stat_seed)["p"]
        out.append({"setting": label, "cell_size": float(cell), "seeds": len(t),
                    "coverage APC %": r["treatment_mean"], "baseline APC %": r["control_mean"],
                    "estimate": r["estimate"], "low": r["low"], "high": r["high"], "p": p,
                    "paper": stats.magnitude_verdict(r["low"], r["high"], PAPER["apc"])})
    order = {s.label: i for i, s in enumerate(SENSITIVITY)}
    return sorted(out, key=lambda r: (order[r["setting"]], r["cell_size"]))


def sensitivity_markdown(rows: list[dict]) -> str:
    """The sensitivity grid as a table (exploratory)."""
    lines = ["| setting | cell side | seeds | coverage APC % | baseline APC % | increase [95 % CI] "
             f"| p (unadjusted) | the paper's +{PAPER['apc']:.1f} % |", "|" + "---|" * 8]
    for r in rows:
        lines.append(f"| {r['setting']} | {r['cell_size']:g} | {r['seeds']} | "
                     f"{r['coverage APC %']:.1f} | {r['baseline APC %']:.1f} | "
                     f"{r['estimate']:+.1f} % [{r['low']:+.1f}, {r['high']:+.1f}] | "
                     f"{r['p']:.3g} | {render.PAPER_READING[r['paper']]} |")
    return "\n".join(lines) + "\n"


def _texts(rows: list, equivalence: list, evidence: Any) -> dict[str, str]:
    grid = evidence.frames["sensitivity"]
    return {"sensitivity": sensitivity_markdown(sensitivity_rows(grid, evidence.settings))}


def lattice_rows(measured: Any) -> list[dict]:
    """Exploratory: the agent lattice at every cell factor, for every comparison."""
    lattice, settings, out = measured.extra["lattice"], measured.settings, []
    for factor in lattice["baseline"].columns:
        for pair in COMPARISONS:
            t, c = (lattice[m].loc[list(settings.seeds), factor].to_numpy(np.float64)
                    for m in pair)
            r = stats.paired_bootstrap(t, c, "percent", resamples=settings.resamples,
                                       seed=settings.stat_seed)
            out.append({"cell factor": float(factor), "comparison": f"{pair[0]} vs {pair[1]}",
                        "treatment cells": r["treatment_mean"], "control cells": r["control_mean"],
                        "estimate": r["estimate"], "low": r["low"], "high": r["high"]})
    return out


ANALOGUE = {"agent_lattice": "lattice", "agent_apc": "apc_per_batch", "reward": "reward",
            "greedy_best": "greedy_best", "greedy_final": "greedy_best"}
"""The first study's per-seed column whose variance stands in for each endpoint in the power
table written before the runs."""

POWER = 0.8
"""The probability of detecting the effect that the power table gives."""


def power_rows(first_study: pd.DataFrame, n: int, alpha: float = 0.05) -> list[dict]:
    """One row per endpoint and comparison: the first study's stand-in (`ANALOGUE`), its control
    mean, the sd of its paired differences, and the minimum detectable effect at `n` seeds at
    the strictest Holm level of its family (alpha / m), in the endpoint's unit and in percent of
    the control mean. `first_study`: the first study's per-seed evidence (columns method, seed
    and the endpoints)."""
    size = {f: sum(e.family == f for e in ENDPOINTS) * len(COMPARISONS) for f in ("coverage",
                                                                                   "reward")}
    rows = []
    for e in ENDPOINTS:
        column, level = ANALOGUE[e.key], alpha / size[e.family]
        for treatment, control in COMPARISONS:
            t, c = (first_study[first_study["method"] == m].set_index("seed")[column]
                    for m in (treatment, control))
            sd = float((t - c.reindex(t.index)).dropna().std(ddof=1))
            mde = stats.minimum_detectable_effect(sd, n, level, POWER)
            rows.append({"endpoint": e.key, "comparison": f"{treatment} vs {control}",
                         "stand-in": column, "control mean": float(c.mean()),
                         "sd of differences": sd, "alpha": level, "seeds": n,
                         "detectable": mde, "detectable %": 100 * mde / abs(float(c.mean())),
                         "family size": size[e.family]})
    return rows


def power_markdown(rows: list[dict], source: str) -> str:
    """The power table with what it assumes."""
    lines = ["| endpoint | comparison | first-study stand-in | sd of paired differences | "
             "level (Holm's strictest) | detectable effect (80 % power) |", "|" + "---|" * 6]
    for r in rows:
        lines.append(f"| {r['endpoint']} | {r['comparison']} | {r['stand-in']} | "
                     f"{r['sd of differences']:.3g} | {r['alpha']:.4f} | {r['detectable']:.3g} "
                     f"({r['detectable %']:.1f} % of the control's mean {r['control mean']:.3g}) |")
    sizes = ", ".join(f"{e.family} {next(r['family size'] for r in rows if r['endpoint'] == e.key)}"
                      for e in {e.family: e for e in ENDPOINTS}.values())
    return ("\n".join(lines) + f"\n\nAt n = {rows[0]['seeds']} seeds per method, paired, "
            "two-sided, t approximation (`replication.analysis.stats.minimum_detectable_effect`); "
            "level: alpha / m, the level Holm's smallest p must pass in a family of m rows "
            f"({sizes}). sd: the first study's per-seed differences ({source}), under the classic "
            "DQN and every stored state: planning numbers for endpoints that count only the "
            "agent's states under Double DQN.\n")


PROFILES = {"reward": "training return, last 100 episodes",
            "greedy_best": "best checkpoint, fresh greedy return",
            "greedy_final": "final network, fresh greedy return"}
"""The reward endpoints whose performance profiles the notebook draws, with their axis labels."""


STUDY = register_study(Study(
    name="agent_coverage",
    title="the second CartPole study",
    question="Does coverage maximization raise the coverage the agent itself reaches (states "
             "from step T of an episode), and the reward under a learner chosen for stability, "
             "and does the RRT add anything to uniform starts?",
    seeds=SEEDS, methods=METHODS, comparisons=COMPARISONS,
    families={"coverage": "agent coverage", "reward": "+42.3 % reward"},
    endpoints=ENDPOINTS, settings=Settings(), learner="Double DQN", env="CartPole-v1",
    how=_how, plain=_plain, texts=_texts,
    measures=(Measure("lattice", _measure_lattice),
              Measure("sensitivity", _measure_sensitivity, sample=False)),
    evidence=(EvidenceFile("lattice", _lattice_frame),
              EvidenceFile("sensitivity", lambda measured, _: measured.extra["sensitivity"],
                           lambda frame, _: frame)),
    margins=EQUIVALENCE_MARGIN, equivalence=EQUIVALENCE,
    notebook="06_agent_coverage", inputs=("cartpole",),
    parameters=(
        Parameter("runs", quick=10, tiny=10, minimum=MIN_BOOTSTRAP_RUNS, maximum=len(SEEDS),
                  why="the intervals need 10 seeds; the study has 50 fresh ones"),
        Parameter("episodes", quick=40, tiny=20, minimum="k",
                  why="a run needs one batch of k episodes"),
        Parameter("k", quick=20, tiny=10, minimum=10,
                  why="a batch must hold enough states for a t-SNE fit"),
        Parameter("states_per_batch", quick=200, tiny=100, minimum=50),
        Parameter("min_step", quick=5, tiny=3, minimum=0),
        Parameter("per_batch_fit_states", quick=100, tiny=50, minimum=50),
        Parameter("lattice_states", quick=500, tiny=200, minimum=50),
        Parameter("eval_every", quick=20, tiny=10, minimum=1, maximum="episodes"),
        Parameter("selection_episodes", quick=2, tiny=2, minimum=1),
        Parameter("fresh_episodes", quick=2, tiny=2, minimum=1),
        Parameter("sensitivity_seeds", quick=10, tiny=10, minimum=MIN_BOOTSTRAP_RUNS,
                  maximum="runs", why="the sensitivity intervals need 10 of the runs' seeds"),
        Parameter("workers", tiny=1),
        Parameter("permutations", quick=2000, tiny=500, minimum=1),
        Parameter("resamples", quick=500, tiny=200, minimum=1),
    ),
))
"""The second study as fixed before its runs."""
