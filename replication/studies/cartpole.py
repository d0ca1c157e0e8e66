"""The first study: do the paper's two CartPole claims replicate?

Everything that affects a primary number is fixed here, in code, before the runs that test it
(the commit that added this study precedes the one that added its results): the seeds, the
scale, the measures and their settings, the endpoints, the comparisons, the tests and the
families whose p-values are Holm-adjusted. The seeds (`SEEDS`, 100-149) were never looked at
before; they are used for these endpoints only, never to choose anything. Every other number the
project prints (seeds 0-49 and the other notebooks) is exploratory: it is not corrected for
multiplicity, and it is where the choices below came from.

Claim 1, "+19.5 % APC at episode 1000", is tested three ways, so that the verdict rests neither on
one map nor on t-SNE: the paper's own per-batch APC, reference-mode APC under balanced maps, and
occupied cells of a lattice in the standardized raw state space. Claim 2, "+42.3 % reward per
episode", is tested by the paper's own metric and three secondaries that an end-of-run collapse
of the learner cannot decide (`ENDPOINTS`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from replication.analysis.endpoints import censoring, greedy_endpoints
from replication.analysis.report import PAPER_CARTPOLE as PAPER
from replication.analysis.stats import MIN_BOOTSTRAP_RUNS
from replication.experiment.config import CoverageConfig, TrainConfig
from replication.experiment.measure import final_apc
import replication.studies.render as render
from replication.studies.measures import final_reference_apc, lattice_table, random_policy_states
from replication.studies.registry import register_study
from replication.studies.spec import Endpoint, EvidenceFile, Measure, Parameter, Study
from replication.studies.values import training_return
from replication.validation import check_int

__all__ = ["SEEDS", "EXPLORATORY_SEEDS", "METHODS", "COMPARISONS", "PAPER", "ENDPOINTS",
           "Settings", "STUDY", "lattice_rows"]

SEEDS = tuple(range(100, 150))
"""Fresh seeds for the primary endpoints only (50 per method, as the paper's 50 runs)."""

EXPLORATORY_SEEDS = tuple(range(0, 50))
"""The seeds every earlier result and every choice of this study came from."""

METHODS = ("baseline", "coverage", "uniform")
"""The methods trained on the study's seeds: the paper's two and the uniform-start control."""

COMPARISONS = (("coverage", "baseline"), ("coverage", "uniform"))
"""(treatment, control): the paper's claim, and whether the RRT adds anything to spreading the
starts uniformly over the same box (the exploratory finding was that it does not)."""


def _apc(measured: Any, method: str) -> pd.Series:
    return 100 * final_apc(measured.runs[method].coverage, "per-batch")


def _lattice(measured: Any, method: str) -> pd.Series:
    return measured.extra["lattice"][method][measured.settings.lattice_primary]


def _greedy(column: str):
    def value(measured: Any, method: str) -> pd.Series:
        s = measured.settings
        return greedy_endpoints(measured.runs[method].greedy, s.selection_episodes, s.solved,
                                s.early_episodes, s.episodes)[column]
    return value


def _balanced(evidence: Any, pair: tuple[str, str], seeds: list[int]) -> tuple:
    maps = evidence.frames["balanced"][pair]
    return tuple(maps[m].loc[:, seeds].to_numpy(np.float64) * 100 for m in pair)


ENDPOINTS = (
    Endpoint("apc_per_batch", "apc", "APC, per-batch t-SNE fits (the paper's measure)",
             "Does the paper's own measure, APC of a t-SNE fit per batch of every stored state, "
             "rise by episode {episodes}?", "percentage points", value=_apc, paper=PAPER["apc"]),
    Endpoint("apc_balanced", "apc", "APC, reference mode, balanced maps",
             "Does APC rise when every batch is placed into maps fitted on both compared "
             "methods' states in equal shares ({map_count} map seeds)?", "percentage points",
             paper=PAPER["apc"], pooled=True, paired=_balanced),
    Endpoint("lattice", "apc", "occupied cells of the standardized state lattice",
             "Do the runs visit more cells of a fixed lattice in the raw state space, with no "
             "t-SNE and no reference region?", "cells", value=_lattice),
    Endpoint("reward", "reward", "training return, last {last} episodes (the paper's metric)",
             "Is the mean training return of episodes {last_window} higher?", "return",
             value=training_return, paper=PAPER["reward"]),
    Endpoint("greedy_best", "reward", "best greedy checkpoint, re-evaluated on fresh episodes",
             "Is the best network a run produced better, judged on greedy episodes that did "
             "not choose it?", "return", value=_greedy("greedy_best")),
    Endpoint("episodes_to_solve", "reward", "episodes until a greedy evaluation reaches 475",
             "Does a run reach CartPole's solved level sooner (restricted mean, censored at "
             "the budget)?", "episodes", value=_greedy("episodes_to_solve"),
             higher_is_better=False),
    Endpoint("greedy_auc", "reward", "greedy return, mean over the first {early_episodes} "
             "episodes", "Is the greedy return higher early, where the exploratory runs peaked "
             "(around episode 250)?", "return", value=_greedy("greedy_auc")),
)
"""Every primary endpoint; each is tested for every pair of `COMPARISONS`."""


@dataclass(frozen=True)
class Settings:
    """The scale and the settings of every measure of the study."""

    seeds: tuple[int, ...] = SEEDS
    """Seeds per method (`SEEDS`)."""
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

    def train_config(self, method: str) -> TrainConfig:
        """The training config of `method` (defaults of CartPole and of the method otherwise)."""
        return TrainConfig(method=method, episodes=self.episodes, k=self.k,
                           states_per_batch=self.states_per_batch, eval_every=self.eval_every,
                           eval_episodes=self.selection_episodes + self.fresh_episodes)

    def coverage(self) -> CoverageConfig:
        """The APC pass of the paper's measure."""
        return CoverageConfig(cell_size=self.cell_size, modes=("per-batch",),
                              per_batch_fit_states=self.per_batch_fit_states,
                              embedding_seeds=())

    def balanced_maps(self, treatment: str, control: str) -> list[CoverageConfig]:
        """The APC passes of reference mode for the comparison `treatment` vs `control`: one per
        map seed, each map pooling the two methods' stored states in equal shares."""
        return [CoverageConfig(cell_size=self.cell_size, modes=("reference",),
                               reference="pooled", pooled_methods=(treatment, control),
                               reference_states=self.map_states, reference_seed=seed,
                               embedding_seeds=()) for seed in self.map_seeds]


def _measure_balanced(measured: Any, root: Any, workers: Any, progress: bool) -> dict:
    """(treatment, control) -> method -> final APC, a row per map seed, a column per seed."""
    s = measured.settings
    return {pair: final_reference_apc({m: measured.configs[m] for m in pair}, measured.seeds,
                                      s.balanced_maps(*pair), s.map_seeds, root, workers,
                                      progress)
            for pair in COMPARISONS}


def _measure_lattice(measured: Any, root: Any, workers: Any, progress: bool) -> dict:
    """method -> occupied lattice cells, a row per seed, a column per cell side."""
    s = measured.settings
    states = random_policy_states("cartpole", s.lattice_states)
    center, scale = states.mean(axis=0), states.std(axis=0)
    return {m: lattice_table(t.states, center, scale, s.lattice_cells)
            for m, t in measured.runs.items()}


def _balanced_frame(measured: Any, per_seed: dict) -> pd.DataFrame:
    return pd.concat({(t, c, m): frame.stack().rename("apc")
                      for (t, c), methods in measured.extra["balanced"].items()
                      for m, frame in methods.items()},
                     names=["treatment", "control", "method", "map", "seed"]).reset_index()


def _read_balanced(maps: pd.DataFrame, settings: Settings) -> dict:
    out = {}
    for pair in COMPARISONS:
        rows = maps[(maps["treatment"] == pair[0]) & (maps["control"] == pair[1])]
        out[pair] = {m: rows[rows["method"] == m].pivot(index="map", columns="seed",
                                                        values="apc") for m in pair}
    return out


def _censoring_frame(measured: Any, per_seed: dict) -> pd.DataFrame:
    solved = pd.concat({m: f["solved"] for m, f in per_seed.items()}, names=["method"])
    by = solved.groupby(level="method", sort=False)
    return pd.DataFrame({"runs": by.size(), "reached": by.sum(),
                         "censored": by.size() - by.sum()}).reset_index()


def _how(rows: list, evidence: Any) -> str:
    s, first = evidence.settings, rows[0]
    reached = censoring(evidence.per_seed)
    never = ", ".join(f"{m}: {runs - ok} of {runs} runs never reached it"
                      for m, (ok, runs) in reached.items())
    return (f"Each row: {first.seeds} seeds per method ({evidence.study.seeds_text(s)}), paired "
            f"by seed, the classic DQN. Intervals: paired percentile bootstrap over seeds; the "
            f"balanced-map rows resample seeds and the {max(r.maps for r in rows)} map seeds "
            "independently (a crossed bootstrap, so the map-to-map variance is in the "
            f"interval). p: two-sided sign-flip permutation test of the per-seed differences "
            f"({first.test}), Holm-adjusted within each claim's family "
            f"({sum(r.family == 'apc' for r in rows)} APC rows, "
            f"{sum(r.family == 'reward' for r in rows)} reward rows); a sign is established at "
            f"Holm p < {evidence.study.alpha}. The balanced-map rows answer two questions: their "
            "interval also resamples the map seeds (would other maps give this?), their p tests "
            "the per-seed differences averaged over these maps (it holds the maps fixed). The "
            "paper's +19.5 % and +42.3 % are read as relative increases (our 'increase' column); "
            "where a row is in percentage points, the verdict also reads them as points. "
            f"Episodes to {s.solved:g}: fewer is better; a run whose greedy evaluations never "
            f"reach {s.solved:g} counts as the budget ({never}).")


def _paper_metric(rows: list, evidence: Any) -> str:
    r = next(r for r in rows if r.paper)
    replicates = {render.REPLICATES: "replicates in sign",
                  render.UNDECIDED: "does not replicate (no sign established)",
                  render.OPPOSITE: "does not replicate (the opposite sign is established)"}[r.sign]
    name = render.name_of(r.endpoint, evidence).split(" (")[0]
    return (f"On the paper's own measure ({name}) the claim {replicates}: {r.estimate:+.1f} % "
            f"[{r.low:+.1f}, {r.high:+.1f}], Holm p {render.p_cell(r.p_holm)}; the paper's "
            f"+{r.paper:.1f} %: {render.PAPER_READING[r.magnitude]}")


def _claim_summary(rows: list, family: str, evidence: Any) -> str:
    mine = [r for r in rows if r.family == family]
    per_pair = "; ".join(f"{t} vs {c}: " + render.established(
        [r for r in mine if (r.method, r.control) == (t, c)], evidence)
        for t, c in dict.fromkeys((r.method, r.control) for r in mine))
    text = (f"**{evidence.study.families[family]}**: {_paper_metric(mine, evidence)}. Across its "
            f"endpoints (Holm p < {evidence.study.alpha}), {per_pair}.")
    if family == "reward":
        s = evidence.settings
        text += (" The other reward rows ask other questions than the paper's metric (how good "
                 f"the best network is, how soon a greedy evaluation reaches {s.solved:g}, the "
                 f"greedy return over the first {s.early_episodes} episodes, a window chosen from "
                 "the exploratory seeds 0-49), so they are not counted as support for the "
                 f"paper's +{PAPER['reward']:.1f} %.")
    return text


def _summary(rows: list, equivalence: list, evidence: Any) -> dict[str, str]:
    kind = ("fresh confirmatory seeds" if all(r.confirmatory for r in rows)
            else "seeds of settings other than the fixed ones (exploratory)")
    text = (f"On {rows[0].seeds} {kind} per method: "
            + " ".join(_claim_summary(rows, f, evidence) for f in evidence.study.families) + "\n")
    return {"summary": text}


def _plain(rows: list, equivalence: list, evidence: Any) -> str:
    row = {(r.endpoint, r.method, r.control): r for r in rows}
    paper = row["apc_per_batch", "coverage", "baseline"]
    over_uniform = [r for r in rows if r.family == "apc" and r.control == "uniform"]
    if paper.sign != render.REPLICATES:
        text = (f"Coverage maximization does not raise APC on the paper's measure "
                f"({paper.estimate:+.1f} %, no sign established).")
    else:
        text = (f"Coverage maximization raises APC over the env's own starts "
                f"({paper.estimate:+.1f} % on the paper's measure, where the paper reports "
                f"+{PAPER['apc']:.1f} %)")
        if not any(r.sign == render.REPLICATES for r in over_uniform):
            text += (", but not over uniform starts in the same box: the RRT adds no APC we "
                     "could show")
            worse = [r for r in over_uniform if r.sign == render.OPPOSITE]
            if worse:
                text += (f" (uniform starts even do better on {len(worse)} of "
                         f"{len(over_uniform)})")
            text += ("; this study tests no equivalence (the second and fourth studies bound "
                     "what the RRT adds)")
        text += "."
    reward = row["reward", "coverage", "baseline"]
    found = {render.REPLICATES: "replicates in sign", render.UNDECIDED: "does not replicate",
             render.OPPOSITE: "does not replicate (the opposite is established)"}
    text += (f" The +{PAPER['reward']:.1f} % reward claim {found[reward.sign]} on the paper's "
             f"metric, the training return of the last {render.words(evidence)['last']} episodes "
             f"({reward.estimate:+.1f} % [{reward.low:+.1f}, {reward.high:+.1f}]).")
    sooner, uniform = (row["episodes_to_solve", "coverage", c] for c in ("baseline", "uniform"))
    if sooner.sign == render.REPLICATES:
        text += (f" Coverage runs reach a greedy return of {evidence.settings.solved:g} sooner "
                 "than the env's own starts, a question the paper did not ask"
                 + (", but no sooner than uniform starts over the same box: the credit "
                    "belongs to spreading the starts." if uniform.sign != render.REPLICATES
                    else "."))
    return text + "\n"


def lattice_rows(measured: Any) -> list[dict[str, Any]]:
    """Sensitivity (exploratory): the lattice endpoint at every cell side, coverage vs baseline."""
    from replication.analysis import stats

    lattice, settings, rows = measured.extra["lattice"], measured.settings, []
    for cell in settings.lattice_cells:
        t, c = (lattice[m].loc[list(settings.seeds), cell].to_numpy(np.float64)
                for m in ("coverage", "baseline"))
        r = stats.paired_bootstrap(t, c, "percent", resamples=settings.resamples,
                                   seed=settings.stat_seed)
        rows.append({"cell side (sd)": cell, "coverage cells": r["treatment_mean"],
                     "baseline cells": r["control_mean"],
                     "increase %": f"{r['estimate']:+.1f} [{r['low']:+.1f}, {r['high']:+.1f}]"})
    return rows


STUDY = register_study(Study(
    name="cartpole",
    title="the first CartPole study",
    question="Do the paper's two CartPole claims, +19.5 % APC and +42.3 % reward per episode "
             "at episode 1000, replicate on fresh seeds?",
    seeds=SEEDS, methods=METHODS, comparisons=COMPARISONS,
    families={"apc": "Claim 1, +19.5 % APC", "reward": "Claim 2, +42.3 % reward"},
    endpoints=ENDPOINTS, settings=Settings(), learner="the classic DQN", env="CartPole-v1",
    how=_how, plain=_plain, texts=_summary,
    measures=(Measure("balanced", _measure_balanced, sample=False),
              Measure("lattice", _measure_lattice)),
    evidence=(EvidenceFile("balanced", _balanced_frame, _read_balanced),
              EvidenceFile("censoring", _censoring_frame)),
    extra_columns={"solved": _greedy("solved"), "steps_to_solve": _greedy("steps_to_solve")},
    interval="crossed",
    not_compared={"apc_balanced": "reference-mode APC under balanced maps is not the paper's "
                                  "per-batch measure (decided after the study was fixed, at "
                                  "commit 382019e, before its results were read)"},
    notebook="05_verdict",
    parameters=(
        Parameter("runs", quick=10, tiny=10, minimum=MIN_BOOTSTRAP_RUNS, maximum=len(SEEDS),
                  why="the intervals need 10 seeds; the study has 50 fresh ones"),
        Parameter("episodes", quick=40, tiny=20, minimum="k",
                  why="a run needs one batch of k episodes"),
        Parameter("k", quick=20, tiny=10, minimum=10,
                  why="a batch must hold enough states for a t-SNE fit"),
        Parameter("states_per_batch", quick=200, tiny=100, minimum=50),
        Parameter("per_batch_fit_states", quick=100, tiny=50, minimum=50),
        Parameter("map_states", quick=300, tiny=200, minimum=50),
        Parameter("map_seeds", quick=2, tiny=2, minimum=1),
        Parameter("eval_every", quick=20, tiny=10, minimum=1, maximum="episodes"),
        Parameter("selection_episodes", quick=2, tiny=2, minimum=1),
        Parameter("fresh_episodes", quick=2, tiny=2, minimum=1),
        Parameter("early_episodes", quick=20, tiny=10, minimum=1),
        Parameter("lattice_states", quick=500, tiny=200, minimum=50),
        Parameter("workers", tiny=1),
        Parameter("permutations", quick=2000, tiny=500, minimum=1),
        Parameter("resamples", quick=500, tiny=200, minimum=1),
    ),
))
"""The first study as fixed before its runs."""
