"""The fourth study: what the trained policy covers, the method's own free parameters, and reward
at equal env-step budgets, under a learner chosen for a final network that does not collapse.

Fixed in code, with its power table (``power.md``) and its learner's choice (``tuning.md``,
`replication.studies.tuning`), before any of its runs, on seeds never used before (`SEEDS`,
400-449), 50 runs per method of baseline, coverage and uniform at the paper's 1000 episodes:

1. **What the trained policy covers** (the assurance question the paper motivates): each run's
   final and best networks play greedily from one start per cell of a 10 x 10 (x, theta) grid
   over the termination box (the same starts for every method); their mean return, and the
   lattice cells their rollouts pass through.
2. **Start placement removed honestly**: a T curve of stored-state coverage, counting the same
   number of states per method and run (drawn after the step filter), with the correlation of
   the state at step T with its episode's start at each T.
3. **The method's free parameters**: RRT step x epsilon decay (`RRT_GRID`) on the first 20 seeds
   (coverage runs only: the study's baseline and uniform runs of those seeds pair with every
   setting), and the paper's APC at cell sides 0.25-2 from the same per-batch fits.
4. **Reward at equal env-step budgets**: the greedy return from the default starts over the first
   `Settings.auc_budget` env steps (area under the curve), and the final network's greedy
   return, beside the paper's training-return metric.

Paired studentized bootstrap intervals, two-sided sign-flip p, Holm within each family; an
equivalence test of coverage vs uniform (margins half the paper's effects) and a non-inferiority
test of coverage vs baseline (greedy return at equal steps, best network held out), each with
its power. The T curve, the RRT grid and the cell sides are exploratory.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from replication.analysis import stats
from replication.analysis.endpoints import greedy_auc_budget
from replication.analysis.render import interval_cell
from replication.analysis.report import PAPER_CARTPOLE as PAPER
from replication.analysis.stats import MIN_BOOTSTRAP_RUNS
from replication.experiment.config import CoverageConfig, TrainConfig
from replication.experiment.evaluation import held_out
from replication.experiment.measure import final_apc
from replication.methods import CoverageParams
import replication.studies.render as render
from replication.studies.measures import cartpole_lattice_unit, t_curve, trained_and_measured
from replication.studies.registry import register_study
from replication.studies.spec import Endpoint, EvidenceFile, Measure, Parameter, Study
from replication.studies.tuning import CANDIDATES
from replication.studies.values import best_greedy, training_return
from replication.validation import check_int, check_positive

__all__ = ["SEEDS", "METHODS", "COMPARISONS", "LEARNER", "ENDPOINTS", "EQUIVALENCE_MARGIN",
           "MARGIN", "NON_INFERIORITY", "RRT_GRID", "CELL_SIZES", "T_STEPS", "Settings", "STUDY", "ANALOGUE",
           "power_rows", "power_markdown", "t_curve_rows", "rrt_rows", "cell_rows", "PROFILES"]

SEEDS = tuple(range(400, 450))
"""Fresh seeds, never used before this study (CartPole: 0-49 exploratory, 100-149, 200-249, the
learner searches 1000-1019; highway: 0-9, 300-319, 500-549)."""

METHODS = ("baseline", "coverage", "uniform")
"""The paper's two methods and the uniform-start control over the same box."""

COMPARISONS = (("coverage", "baseline"), ("coverage", "uniform"), ("uniform", "baseline"))
"""(treatment, control): the paper's claim; whether the RRT adds anything to uniform starts; and
whether spreading the starts alone does what the paper credits to coverage maximization."""

LEARNER = "double+polyak+lr-decay"
"""The DQN variant of every run (a key of `replication.studies.tuning.CANDIDATES`), chosen by
`replication.studies.tuning.CRITERION` on its tuning seeds before this study (``tuning.md``): no
candidate met the criterion (final network at 475 in 80 % of the tuning runs); this one came
closest, and is named as such."""

RRT_GRID = tuple((step, decay) for decay in (0.998, 0.9995) for step in (0.02, 0.1, 0.5))
"""(RRT step, epsilon decay) of the free-parameter grid: steps spanning ``benchmarks/
rrt_step_result.md`` (0.02 leaves the tree twice as far from probes; from 0.1 up it is the same),
the paper's decay and a slower one (epsilon 0.61 at episode 1000 instead of 0.14). Ours: 0.1,
0.998."""

CELL_SIZES = (0.25, 0.5, 1.0, 2.0)
"""Cell sides of the paper's per-batch APC counted from the same fits (ours: 2; the second study
stopped at 1, where the increase was still growing as cells shrank)."""

T_STEPS = (0, 10, 20, 50, 100, 200)
"""The steps T of the T curve."""

EQUIVALENCE_MARGIN = {"apc_per_batch": 9.75, "agent_lattice": 9.75, "held_out_best": 21.15}
"""Equivalence margins of coverage vs uniform, percent of uniform's mean: half the paper's
effects (+19.5 % coverage, +42.3 % reward), Bonferroni over the three endpoints. The held-out
return of the best network, not the final one: the final network's spread (runs that collapse)
leaves an equivalence test of it no power at 50 seeds (``power.md``)."""

MARGIN = 10.0
"""Non-inferiority margin of coverage vs baseline, percent of the baseline's mean."""

NON_INFERIORITY = {"greedy_auc": MARGIN, "held_out_best": MARGIN}
"""The endpoints of the non-inferiority test ("coverage maximization costs at most 10 %"): the
greedy return at equal env steps and the best network's held-out return (the final network's,
like its equivalence test, would have no power)."""


def _grid_return(network: str) -> Any:
    def value(measured: Any, method: str) -> pd.Series:
        returns = measured.extra["held_out"][method][network][0]
        return returns[returns["kind"] == "grid"].groupby("seed")["return"].mean()
    return value


def _rollout_cells(measured: Any, method: str) -> pd.Series:
    cells = measured.extra["held_out"][method]["final"][1]
    return cells[cells["factor"] == 1.0].set_index("seed")["cells"].astype(np.float64)


def _handled(measured: Any, method: str) -> pd.Series:
    returns = measured.extra["held_out"][method]["final"][0]
    grid = returns[returns["kind"] == "grid"]
    return 100 * (grid["return"] >= measured.settings.max_return).groupby(grid["seed"]).mean()


def _apc(measured: Any, method: str) -> pd.Series:
    return 100 * final_apc(measured.runs[method].coverage, "per-batch",
                           measured.settings.cell_size).reindex(measured.seeds)


def _agent_lattice(measured: Any, method: str) -> pd.Series:
    curve = measured.extra["t_curve"][method]
    at = curve[curve["T"] == measured.settings.min_step]
    return at.set_index("seed")["cells"].astype(np.float64)


def _auc(measured: Any, method: str) -> pd.Series:
    s = measured.settings
    return greedy_auc_budget(measured.runs[method].greedy, s.selection_episodes, s.auc_budget)


def _final(measured: Any, method: str) -> pd.Series:
    returns = measured.extra["held_out"][method]["final"][0]
    return returns[returns["kind"] == "default"].groupby("seed")["return"].mean()


ENDPOINTS = (
    Endpoint("held_out_final", "policy", "final network, greedy return from the {grid}x{grid} "
             "held-out grid of starts over the termination box",
             "Does the network a run ends with handle more of the state space: a higher mean "
             "greedy return from starts spread over every allowed position and angle (the same "
             "starts for every method; the baseline never started there)?", "return",
             value=_grid_return("final")),
    Endpoint("held_out_best", "policy", "best network, greedy return from the held-out grid",
             "Does the best network a run produced (chosen on default-start episodes) handle "
             "more of the state space?", "return", value=_grid_return("best")),
    Endpoint("rollout_lattice", "policy", "final network: lattice cells its held-out rollouts "
             "pass through",
             "Do the final network's greedy rollouts from the same held-out starts pass through "
             "more cells of the termination-bound lattice (more cells can also mean wandering: "
             "read it beside the return)?", "cells", value=_rollout_cells),
    Endpoint("apc_per_batch", "coverage", "APC, per-batch t-SNE fits of every stored state "
             "(the paper's measure)",
             "Does the paper's own measure rise at episode {episodes}?", "percentage points",
             value=_apc, paper=PAPER["apc"]),
    Endpoint("agent_lattice", "coverage", "agent coverage: lattice cells of {equal_states} stored "
             "states from step {min_step}, the same count for every run",
             "Do the agents reach more of the state space after the start, counted on the same "
             "number of states per run?", "cells", value=_agent_lattice),
    Endpoint("greedy_auc", "reward", "greedy return from the default starts over the first "
             "{auc_budget} env steps (area under the curve)",
             "At an equal budget of env steps, do the networks of the run play better from "
             "CartPole's own starts?", "return", value=_auc),
    Endpoint("greedy_final", "reward", "final network, greedy return from the default starts",
             "Is the network a run ends with better from CartPole's own starts ({held_out_episodes} "
             "episodes)?", "return", value=_final),
    Endpoint("reward", "reward", "training return, last {last} episodes (the paper's metric)",
             "Is the mean training return of episodes {last_window} higher (each method from "
             "its own starts)?", "return", value=training_return, paper=PAPER["reward"]),
)
"""Every primary endpoint; each is tested for every pair of `COMPARISONS`."""


@dataclass(frozen=True)
class Settings:
    """The scale and the settings of every measure of the fourth study."""

    seeds: tuple[int, ...] = SEEDS
    """Seeds per method (`SEEDS`)."""
    episodes: int = 1000
    """Episodes per run (the paper: 1000)."""
    k: int = 100
    """Episodes per APC batch (the paper: 100)."""
    states_per_batch: int = 5000
    """Visited states stored per batch and run, each with its step and episode: enough that the
    T curve draws `equal_states` after the step filter at every T."""
    per_batch_fit_states: int = 2000
    """States of each per-batch t-SNE fit (the first study's 2000)."""
    cell_size: float = 2.0
    """APC cell side in t-SNE units (the project's default)."""
    min_step: int = 20
    """T of the primary agent lattice (the second study's)."""
    equal_states: int = 2000
    """States per run and T counted by the T curve, drawn after the step filter."""
    lattice_cell: float = 0.1
    """Lattice cell side along position and angle, as a fraction of the termination bounds."""
    lattice_velocity_sd: float = 0.5
    """Lattice cell side along the velocities, in sd of default-start random-policy states."""
    lattice_states: int = 5000
    """Default-start random-policy states whose sd gives the velocities' unit."""
    eval_every_steps: int = 5000
    """Env steps between greedy checkpoints (from CartPole's default starts)."""
    selection_episodes: int = 10
    """Greedy episodes per checkpoint that choose the best network."""
    fresh_episodes: int = 10
    """Further greedy episodes per checkpoint that score every checkpoint."""
    auc_budget: int = 50_000
    """Env steps of the greedy area under the curve (every run makes at least this many in 1000
    episodes unless its episodes average under 50 steps; then its last checkpoint holds)."""
    held_out_episodes: int = 100
    """Greedy episodes of each final network from CartPole's default starts."""
    grid: int = 10
    """Held-out starts: one per cell of a grid x grid (x, theta) grid over the termination box."""
    max_return: float = 500.0
    """CartPole-v1's longest episode: a held-out start is handled when the network lasts it."""
    sensitivity_seeds: int = 20
    """The first this many `seeds` enter the free-parameter grid (`RRT_GRID`, `CELL_SIZES`)."""
    last: int = 100
    """Episodes of the paper's reward metric (the last 100 of the run)."""
    permutations: int = 100_000
    """Sign patterns of the Monte Carlo sign-flip test."""
    resamples: int = 5000
    """Bootstrap resamples of every interval."""
    stat_seed: int = 0
    """Seed of the bootstrap and permutation draws."""

    def __post_init__(self) -> None:
        for name in ("episodes", "k", "states_per_batch", "per_batch_fit_states",
                     "equal_states", "lattice_states", "eval_every_steps", "selection_episodes",
                     "fresh_episodes", "auc_budget", "held_out_episodes", "grid", "last",
                     "sensitivity_seeds", "permutations", "resamples"):
            check_int(getattr(self, name), name, minimum=1)
        check_int(self.min_step, "min_step", minimum=0)
        for name in ("cell_size", "lattice_cell", "lattice_velocity_sd", "max_return"):
            check_positive(getattr(self, name), name)
        if len(self.seeds) < 2 or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be at least 2 distinct seeds, got {self.seeds}")
        if self.sensitivity_seeds > len(self.seeds):
            raise ValueError(f"sensitivity_seeds={self.sensitivity_seeds} exceeds the "
                             f"{len(self.seeds)} seeds")
        if self.eval_every_steps >= self.auc_budget:
            raise ValueError(f"eval_every_steps={self.eval_every_steps} must be below "
                             f"auc_budget={self.auc_budget}: the area needs checkpoints in it")

    def train_config(self, method: str, starts: Any = None) -> TrainConfig:
        """The training config of `method` (`starts`: its own parameters, None: its defaults):
        `LEARNER`, every state stored with its step and episode, greedy checkpoints every
        `eval_every_steps` env steps, the best one's weights kept."""
        return TrainConfig(method=method, episodes=self.episodes, k=self.k,
                           states_per_batch=self.states_per_batch, eval_every=0,
                           eval_every_steps=self.eval_every_steps,
                           eval_episodes=self.selection_episodes + self.fresh_episodes,
                           record_steps=True, record_episodes=True,
                           keep_best=self.selection_episodes, starts=starts,
                           dqn=CANDIDATES[LEARNER])

    def coverage(self) -> CoverageConfig:
        """The paper's per-batch APC of every stored state, also at `CELL_SIZES` from the same
        fits."""
        return CoverageConfig(cell_size=self.cell_size, modes=("per-batch",),
                              per_batch_fit_states=self.per_batch_fit_states,
                              embedding_seeds=(),
                              per_batch_cell_sizes=tuple(c for c in CELL_SIZES
                                                         if c != self.cell_size))

    def lattice_unit(self) -> np.ndarray:
        """The termination-bound lattice's cell per state component (the second study's)."""
        return cartpole_lattice_unit(self.lattice_cell, self.lattice_velocity_sd,
                                     self.lattice_states)


PAIRS = {"x": ("s0", "start_x"), "theta": ("s2", "start_theta")}
"""The T curve's correlations: (state column, its episode's start column)."""


def _measure_held_out(measured: Any, root: Any, workers: Any, progress: bool) -> dict:
    s, unit = measured.settings, measured.settings.lattice_unit()
    return {m: {which: held_out(root, c, measured.seeds, unit, which=which,
                                episodes=s.held_out_episodes, grid=s.grid)
                for which in ("final", "best")} for m, c in measured.configs.items()}


def _curve(tables: Any, settings: Settings, unit: np.ndarray, steps: tuple) -> pd.DataFrame:
    return t_curve(tables.states, tables.episodes, unit, steps, settings.equal_states, PAIRS)


def _measure_t_curve(measured: Any, root: Any, workers: Any, progress: bool) -> dict:
    s, unit = measured.settings, measured.settings.lattice_unit()
    steps = tuple(sorted({*T_STEPS, s.min_step}))
    return {m: _curve(t, s, unit, steps) for m, t in measured.runs.items()}


def _measure_rrt(measured: Any, root: Any, workers: Any, progress: bool) -> pd.DataFrame:
    s, unit = measured.settings, measured.settings.lattice_unit()
    seeds = [x for x in s.seeds[:s.sensitivity_seeds] if x in measured.seeds]
    configs = {setting: s.train_config("coverage", CoverageParams(rrt_step=setting[0],
                                                                  epsilon_decay=setting[1]))
               for setting in RRT_GRID}
    runs = trained_and_measured(configs, seeds, s.coverage(), root, workers, progress)
    frames = []
    for (step, decay), tables in runs.items():
        lattice = _curve(tables, s, unit, (s.min_step,)).set_index("seed")["cells"]
        apc = 100 * final_apc(tables.coverage, "per-batch", s.cell_size)
        frames.append(pd.DataFrame({"rrt_step": step, "epsilon_decay": decay, "seed": seeds,
                                    "apc": apc.reindex(seeds).to_numpy(),
                                    "agent_lattice": lattice.reindex(seeds).to_numpy()}))
    return pd.concat(frames, ignore_index=True)


def _held_out_frame(measured: Any, per_seed: dict) -> pd.DataFrame:
    rows = []
    for method, networks in measured.extra["held_out"].items():
        for which, (returns, cells) in networks.items():
            means = returns.groupby(["seed", "kind"])["return"].mean().unstack("kind")
            handled = (returns[returns["kind"] == "grid"]
                       .assign(done=lambda f: f["return"] >= measured.settings.max_return)
                       .groupby("seed")["done"].mean())
            rows.append(pd.DataFrame({"method": method, "network": which, "seed": means.index,
                                      "grid_return": means["grid"].to_numpy(),
                                      "default_return": means["default"].to_numpy(),
                                      "handled_share": handled.reindex(means.index).to_numpy(),
                                      "rollout_cells": cells.set_index("seed")["cells"]
                                      .reindex(means.index).to_numpy()}))
    return pd.concat(rows, ignore_index=True)


def _t_curve_frame(measured: Any, per_seed: dict) -> pd.DataFrame:
    return pd.concat({m: f for m, f in measured.extra["t_curve"].items()},
                     names=["method", "row"]).reset_index("method").reset_index(drop=True)


def _cells_frame(measured: Any, per_seed: dict) -> pd.DataFrame:
    frames = []
    for method, tables in measured.runs.items():
        for size in CELL_SIZES:
            apc = 100 * final_apc(tables.coverage, "per-batch", size)
            frames.append(pd.DataFrame({"method": method, "cell_size": size, "seed": apc.index,
                                        "apc": apc.to_numpy()}))
    return pd.concat(frames, ignore_index=True)


def _how(rows: list, evidence: Any) -> str:
    first, s, study = rows[0], evidence.settings, evidence.study
    counts = ", ".join(f"{sum(r.family == f for r in rows)} {name} rows"
                       for f, name in (("policy", "policy"), ("coverage", "coverage"),
                                       ("reward", "reward")))
    return (f"Each row: {first.seeds} seeds per method ({study.seeds_text(s)}, never used "
            f"before), paired by seed, {study.learner}, {s.episodes} episodes. Intervals: paired "
            "studentized bootstrap over seeds (`benchmarks/intervals_result.md`: the interval "
            "that holds its level at 20 and 50 seeds). p: two-sided sign-flip permutation test "
            f"({first.test}), Holm-adjusted within each family ({counts}). The held-out grid is "
            f"one start per cell of a {s.grid} x {s.grid} grid over the termination box, the same "
            "for every method (the box the coverage and uniform methods start in, which the "
            "baseline never does).")


SHORT = {"apc_per_batch": "the paper's APC", "agent_lattice": "the agent lattice",
         "held_out_best": "the best network's held-out return"}
"""How the sentences name the endpoints of the equivalence test."""


def _best_clause(rows: dict, tests: list) -> str:
    """What the best network's rows add to the answer, as far as they support it."""
    best, over = rows["held_out_best", "coverage", "baseline"], rows["held_out_best", "coverage",
                                                                     "uniform"]
    if best.sign != render.REPLICATES:
        return ""
    bound = next((t for t in tests if t.endpoint == "held_out_best" and t.shown), None)
    if bound is not None:
        said = (f"the RRT adds at most {render.equivalence_bound(bound)}" if bound.high >= 0
                else f"it falls short of uniform's: the interval ends at "
                     f"{render.equivalence_bound(bound)}")
        return ("; the best network a run produced does handle more, but no more than with "
                f"uniform starts in the same box (on its held-out return {said})")
    if over.sign != render.REPLICATES:
        return ("; the best network a run produced does handle more, not shown to be more than "
                "with uniform starts in the same box")
    return "; the best network a run produced does handle more, and more than with uniform starts"


def _answer(rows: list, tests: list) -> str:
    """The study's question, its answer in one sentence (the final network's row decides it: the
    primary endpoint; the best network's rows beside it), then the rows it rests on."""
    row = {(r.endpoint, r.method, r.control): r for r in rows}
    claim, over, spread = ("coverage", "baseline"), ("coverage", "uniform"), ("uniform", "baseline")
    final = row["held_out_final", *claim]
    answer = {render.REPLICATES: "Yes", render.OPPOSITE: "No, it handles less"}.get(
        final.sign, "Not shown")
    tests = [t for t in tests if t.kind == "equivalence"]
    return (f"Does coverage maximization give a policy that handles more of the state space? "
            f"{answer} for the network a run ends with{_best_clause(row, tests)}. "
            f"From held-out starts over the whole "
            f"termination box, against the env's own starts, the final network's greedy "
            f"return: {render.said(final)}; the best network's: "
            f"{render.said(row['held_out_best', *claim])}. Uniform starts against the env's "
            f"own, final: {render.said(row['held_out_final', *spread])}; best: "
            f"{render.said(row['held_out_best', *spread])}. Coverage against uniform, final: "
            f"{render.said(row['held_out_final', *over])}; best: "
            f"{render.said(row['held_out_best', *over])}.")


def _bounds(tests: list) -> str:
    """The equivalence tests as bounds on what the RRT adds over uniform starts: an interval
    ending below 0 says the RRT falls short of uniform there, not that it adds a negative."""
    adds = [t for t in tests if t.high >= 0]
    short = [t for t in tests if t.high < 0]
    parts = []
    if adds:
        parts.append("the RRT adds at most " + ", ".join(
            f"{render.equivalence_bound(t)} on {SHORT.get(t.endpoint, t.endpoint)}" for t in adds))
    if short:
        parts.append("on " + " and ".join(SHORT.get(t.endpoint, t.endpoint) for t in short)
                     + " it falls short of uniform (intervals ending at " + ", ".join(
                         render.equivalence_bound(t) for t in short) + ")")
    return (" Over uniform starts " + "; ".join(parts) + f" (equivalence within half the paper's "
            f"effects shown on {sum(t.shown for t in tests)} of {len(tests)}).")


def _plain(rows: list, tests: list, evidence: Any) -> str:
    row = {(r.endpoint, r.method, r.control): r for r in rows}
    claim = ("coverage", "baseline")
    text = _answer(rows, tests)
    bounds = [t for t in tests if t.kind == "equivalence"]
    if bounds:
        text += _bounds(bounds)
    text += (f" The paper's APC: {render.said(row['apc_per_batch', *claim])} (the paper: "
             f"+{PAPER['apc']:.1f} %); on the same number of the agent's states from step "
             f"{evidence.settings.min_step}: {render.said(row['agent_lattice', *claim])}.")
    text += (f" Greedy return at an equal budget of env steps: "
             f"{render.said(row['greedy_auc', *claim])}; the final network from the default "
             f"starts: {render.said(row['greedy_final', *claim])}; the paper's training-return "
             f"metric: {render.said(row['reward', *claim])} (the paper: "
             f"+{PAPER['reward']:.1f} %).")
    return text + "\n"


def t_curve_rows(curve: pd.DataFrame, settings: Settings) -> list[dict]:
    """Exploratory: per T, each method's mean cells and median start correlations, the runs
    short of `equal_states`, and each comparison's increase with its studentized interval."""
    out = []
    for t, at in curve.groupby("T", sort=True):
        row: dict[str, Any] = {"T": int(t)}
        per = {m: g.set_index("seed").sort_index() for m, g in at.groupby("method")}
        for m, g in per.items():
            row[f"{m} cells"] = float(g["cells"].mean())
            row[f"{m} short"] = int((g["states"] < settings.equal_states).sum())
            for name in PAIRS:
                row[f"{m} r_{name}"] = float(g[f"r_{name}"].median())
        for treatment, control in COMPARISONS:
            t_cells, c_cells = (per[m]["cells"].to_numpy(np.float64) for m in (treatment, control))
            if c_cells.mean() == 0:  # no run of the control reached step T: no percentage
                row[f"{treatment} vs {control}"] = None
                continue
            r = stats.studentized_bootstrap(t_cells, c_cells, resamples=settings.resamples,
                                            seed=settings.stat_seed)
            row[f"{treatment} vs {control}"] = (r["estimate"], r["low"], r["high"])
        out.append(row)
    return out


def _ci(value: tuple | None) -> str:
    return "—" if value is None else f"{value[0]:+.1f} % [{value[1]:+.1f}, {value[2]:+.1f}]"


def t_curve_markdown(rows: list[dict], settings: Settings) -> str:
    """The T curve as a table (exploratory)."""
    lines = ["| T | cells: baseline / coverage / uniform | coverage vs baseline | uniform vs "
             "baseline | coverage vs uniform | r(x at T, start x): baseline / coverage / uniform "
             "| r(theta at T, start theta) | runs short |", "|" + "---|" * 8]
    for r in rows:
        cells = " / ".join(f"{r[f'{m} cells']:.0f}" for m in METHODS)
        rx, rt = (" / ".join(f"{r[f'{m} r_{n}']:.2f}" for m in METHODS) for n in PAIRS)
        short = " / ".join(str(r[f"{m} short"]) for m in METHODS)
        lines.append(f"| {r['T']} | {cells} | {_ci(r['coverage vs baseline'])} | "
                     f"{_ci(r['uniform vs baseline'])} | {_ci(r['coverage vs uniform'])} | "
                     f"{rx} | {rt} | {short} |")
    return ("\n".join(lines) + f"\n\nExploratory. Cells: the termination-bound lattice's occupied "
            f"cells of {settings.equal_states} stored states per run at step T or later, drawn "
            "after the step filter (a run with fewer counts all it has: 'runs short', per "
            "method). r: the median over runs of the Pearson correlation of the state at step "
            "exactly T with its own episode's start: where it is near 1, coverage at that T is "
            "still where the episodes started. Intervals: paired studentized bootstrap over "
            "seeds.\n")


def _pair_effect(t: np.ndarray, c: np.ndarray, settings: Settings) -> dict:
    r = stats.studentized_bootstrap(t, c, resamples=settings.resamples, seed=settings.stat_seed)
    r["p"] = stats.sign_flip_test(t - c, settings.permutations, settings.stat_seed)["p"]
    return r


def rrt_rows(grid: pd.DataFrame, per_seed: dict[str, pd.DataFrame],
             settings: Settings) -> list[dict]:
    """Exploratory: per (RRT step, epsilon decay), that setting's coverage runs vs the study's
    baseline (the paper's APC, where +19.5 % lies) and vs its uniform runs (APC and the agent
    lattice), on the grid's seeds."""
    out = []
    for (step, decay), g in grid.groupby(["rrt_step", "epsilon_decay"], sort=False):
        g = g.set_index("seed").sort_index()
        seeds = list(g.index)
        row = {"rrt_step": float(step), "epsilon_decay": float(decay), "seeds": len(seeds)}
        for key, control in (("apc", "baseline"), ("apc", "uniform"),
                             ("agent_lattice", "uniform")):
            column = "apc_per_batch" if key == "apc" else key
            c = per_seed[control].loc[seeds, column].to_numpy(np.float64)
            row[f"{key} vs {control}"] = _pair_effect(g[key].to_numpy(np.float64), c, settings)
        r = row["apc vs baseline"]
        row["paper"] = stats.magnitude_verdict(r["low"], r["high"], PAPER["apc"])
        out.append(row)
    return out


def rrt_markdown(rows: list[dict]) -> str:
    """The free-parameter grid as a table (exploratory)."""
    lines = ["| RRT step | epsilon decay | seeds | APC vs baseline | the paper's "
             f"+{PAPER['apc']:.1f} % | APC vs uniform | agent lattice vs uniform |",
             "|" + "---|" * 7]
    for r in rows:
        cells = [f"{interval_cell(r[k])}, p {render.p_cell(r[k]['p'])}"
                 for k in ("apc vs baseline", "apc vs uniform", "agent_lattice vs uniform")]
        lines.append(f"| {r['rrt_step']:g} | {r['epsilon_decay']:g} | {r['seeds']} | {cells[0]} | "
                     f"{render.PAPER_READING[r['paper']]} | {cells[1]} | {cells[2]} |")
    return ("\n".join(lines) + "\n\nExploratory: each setting's coverage runs on the study's "
            "first seeds against the same seeds' baseline and uniform runs (which do not use "
            "these parameters). APC: the paper's per-batch APC of every stored state at episode "
            "1000; agent lattice: the primary lattice endpoint's count. Intervals: paired "
            "studentized bootstrap; p: sign-flip, unadjusted.\n")


def cell_rows(cells: pd.DataFrame, settings: Settings) -> list[dict]:
    """Exploratory: the paper's APC at each cell side, coverage vs baseline and vs uniform, on
    every seed."""
    out = []
    for size, g in cells.groupby("cell_size", sort=True):
        per = {m: f.set_index("seed").sort_index()["apc"].to_numpy(np.float64)
               for m, f in g.groupby("method")}
        row = {"cell_size": float(size), "seeds": len(per["baseline"]),
               **{f"{m} APC %": float(v.mean()) for m, v in per.items()}}
        for control in ("baseline", "uniform"):
            row[f"vs {control}"] = _pair_effect(per["coverage"], per[control], settings)
        r = row["vs baseline"]
        row["paper"] = stats.magnitude_verdict(r["low"], r["high"], PAPER["apc"])
        out.append(row)
    return out


def cell_markdown(rows: list[dict]) -> str:
    """The cell sides as a table (exploratory)."""
    lines = ["| cell side | seeds | APC %: baseline / coverage / uniform | coverage vs baseline | "
             f"the paper's +{PAPER['apc']:.1f} % | coverage vs uniform |", "|" + "---|" * 6]
    for r in rows:
        means = " / ".join(f"{r[f'{m} APC %']:.1f}" for m in METHODS)
        cells = [interval_cell(r[k]) for k in ("vs baseline", "vs uniform")]
        lines.append(f"| {r['cell_size']:g} | {r['seeds']} | {means} | {cells[0]} | "
                     f"{render.PAPER_READING[r['paper']]} | {cells[1]} |")
    return ("\n".join(lines) + "\n\nExploratory: the same per-batch t-SNE fits counted on grids "
            "of each cell side (t-SNE units). Intervals: paired studentized bootstrap.\n")


def _texts(rows: list, tests: list, evidence: Any) -> dict[str, str]:
    s, frames = evidence.settings, evidence.frames
    return {"answer": _answer(rows, tests) + "\n",
            "t_curve": t_curve_markdown(t_curve_rows(frames["t_curve"], s), s),
            "rrt_grid": rrt_markdown(rrt_rows(frames["rrt_grid"], evidence.per_seed, s)),
            "cells": cell_markdown(cell_rows(frames["cells"], s))}


ANALOGUE = {"held_out_final": ("agent_coverage", "greedy_final"),
            "held_out_best": ("agent_coverage", "greedy_best"),
            "rollout_lattice": ("agent_coverage", "agent_lattice"),
            "apc_per_batch": ("cartpole", "apc_per_batch"),
            "agent_lattice": ("agent_coverage", "agent_lattice"),
            "greedy_auc": ("cartpole", "greedy_auc"),
            "greedy_final": ("agent_coverage", "greedy_final"),
            "reward": ("agent_coverage", "reward")}
"""(study, per-seed column) whose spread stands in for each endpoint in the power table written
before the runs: no earlier study measured held-out returns, rollout lattices or an equal-count
lattice, so the nearest of the first two studies' endpoints stands in."""

POWER = 0.8
"""The probability of detecting the effect the power table gives."""


def _paired(frame: pd.DataFrame, column: str, pair: tuple[str, str]) -> tuple[pd.Series, ...]:
    t, c = (frame[frame["method"] == m].set_index("seed")[column] for m in pair)
    return t, c.reindex(t.index)


def power_rows(inputs: dict[str, pd.DataFrame], n: int, alpha: float = 0.05) -> list[dict]:
    """One row per endpoint and comparison: its stand-in (`ANALOGUE`), the sd of the paired
    differences, the minimum detectable effect at `n` seeds at Holm's strictest level of its
    family, the seeds that would detect 10 % of the control mean, and the power of the margin
    tests (equivalence: each one-sided half at alpha / 3; non-inferiority: alpha / 2) at a true
    increase of 0. `inputs`: study name -> its per-seed evidence."""
    size = {f: sum(e.family == f for e in ENDPOINTS) * len(COMPARISONS)
            for f in ("policy", "coverage", "reward")}
    ni = set(NON_INFERIORITY)
    rows = []
    for e in ENDPOINTS:
        study, column = ANALOGUE[e.key]
        level = alpha / size[e.family]
        for pair in COMPARISONS:
            t, c = _paired(inputs[study], column, pair)
            sd, mean = float((t - c).dropna().std(ddof=1)), abs(float(c.mean()))
            margin, tests = ((EQUIVALENCE_MARGIN.get(e.key), len(EQUIVALENCE_MARGIN))
                             if pair == ("coverage", "uniform") else
                             (MARGIN if e.key in ni and pair == ("coverage", "baseline") else None,
                              len(ni)))
            power = (None if margin is None else stats.non_inferiority_power(
                sd, margin / 100 * mean, n, alpha / tests))
            if power is not None and pair == ("coverage", "uniform"):  # both one-sided halves
                power = max(0.0, 2 * power - 1)
            rows.append({"endpoint": e.key, "comparison": f"{pair[0]} vs {pair[1]}",
                         "stand-in": f"{study}: {column}", "control mean": float(c.mean()),
                         "sd of differences": sd, "alpha": level, "seeds": n,
                         "detectable": stats.minimum_detectable_effect(sd, n, level, POWER),
                         "seeds for 10 %": stats.seeds_for_effect(sd, 0.1 * mean, level, POWER),
                         "margin power": power, "family size": size[e.family]})
    for r in rows:
        r["detectable %"] = 100 * r["detectable"] / abs(r["control mean"])
    return rows


def power_markdown(rows: list[dict], source: str) -> str:
    """The power table with what it assumes."""
    lines = ["| endpoint | comparison | stand-in | sd of paired differences | level (Holm's "
             "strictest) | detectable effect (80 % power) | seeds to detect 10 % | power of its "
             "margin test |", "|" + "---|" * 8]
    for r in rows:
        margin = "—" if r["margin power"] is None else f"{r['margin power']:.2f}"
        lines.append(f"| {r['endpoint']} | {r['comparison']} | {r['stand-in']} | "
                     f"{r['sd of differences']:.3g} | {r['alpha']:.4f} | {r['detectable']:.3g} "
                     f"({r['detectable %']:.1f} % of the control's mean {r['control mean']:.3g})"
                     f" | {r['seeds for 10 %']} | {margin} |")
    family = {e.family: next(r["family size"] for r in rows if r["endpoint"] == e.key)
              for e in ENDPOINTS}
    sizes = ", ".join(f"{f} {n}" for f, n in family.items())
    return ("\n".join(lines) + f"\n\nAt n = {rows[0]['seeds']} seeds per method, paired, "
            "two-sided, t approximation (`replication.analysis.stats.minimum_detectable_effect`, "
            "`seeds_for_effect`); level: alpha / m, the level Holm's smallest p must pass in a "
            f"family of m rows ({sizes}). Margin tests, were the true increase 0: equivalence "
            f"of coverage vs uniform (margins {EQUIVALENCE_MARGIN} %, both one-sided halves at "
            f"alpha / {len(EQUIVALENCE_MARGIN)}) and non-inferiority of coverage vs baseline "
            f"(margin {MARGIN:g} %, alpha / 2; `non_inferiority_power`). sd: the earlier studies' "
            f"per-seed differences ({source}), planning numbers for endpoints none of them "
            "measured under this study's learner.\n")


PROFILES = {"held_out_final": "final network, held-out grid return",
            "greedy_final": "final network, default-start greedy return",
            "greedy_auc": "greedy return over the first 50,000 env steps"}
"""The endpoints whose performance profiles the notebook draws, with their axis labels."""


STUDY = register_study(Study(
    name="policy_coverage",
    title="the fourth CartPole study",
    question="Does coverage maximization give a policy that handles more of the state space, "
             "does agent coverage survive counting equal states after the start, do the RRT's "
             "own parameters change the answer, and is reward better at equal env steps?",
    seeds=SEEDS, methods=METHODS, comparisons=COMPARISONS,
    families={"policy": "the policy covers more", "coverage": "+19.5 % coverage",
              "reward": "+42.3 % reward"},
    endpoints=ENDPOINTS, settings=Settings(),
    learner=("Double DQN with Polyak targets and a decaying learning rate (the tuning's best, "
             "short of its stability criterion)"),
    env="CartPole-v1", how=_how, plain=_plain, texts=_texts,
    extra_columns={"handled_final": _handled, "greedy_best": best_greedy},
    measures=(Measure("held_out", _measure_held_out),
              Measure("t_curve", _measure_t_curve),
              Measure("rrt_grid", _measure_rrt, sample=False)),
    evidence=(EvidenceFile("held_out", _held_out_frame),
              EvidenceFile("t_curve", _t_curve_frame, lambda frame, _: frame),
              EvidenceFile("rrt_grid", lambda measured, _: measured.extra["rrt_grid"],
                           lambda frame, _: frame),
              EvidenceFile("cells", _cells_frame, lambda frame, _: frame)),
    interval="studentized",
    margins=EQUIVALENCE_MARGIN, equivalence=("coverage", "uniform"),
    non_inferiority=NON_INFERIORITY,
    notebook="08_policy_coverage", inputs=("cartpole", "agent_coverage"),
    parameters=(
        Parameter("runs", quick=10, tiny=10, minimum=MIN_BOOTSTRAP_RUNS, maximum=len(SEEDS),
                  why="the intervals need 10 seeds; the study has 50 fresh ones"),
        Parameter("episodes", quick=40, tiny=20, minimum="k",
                  why="a run needs one batch of k episodes"),
        Parameter("k", quick=20, tiny=10, minimum=10,
                  why="a batch must hold enough states for a t-SNE fit"),
        Parameter("states_per_batch", quick=300, tiny=100, minimum=50),
        Parameter("per_batch_fit_states", quick=100, tiny=50, minimum=50),
        Parameter("min_step", quick=5, tiny=3, minimum=0),
        Parameter("equal_states", quick=200, tiny=50, minimum=1),
        Parameter("lattice_states", quick=500, tiny=200, minimum=50),
        Parameter("eval_every_steps", quick=200, tiny=100, minimum=1,
                  maximum=lambda p: p["auc_budget"] - 1,
                  why="the area under the curve needs checkpoints inside its budget"),
        Parameter("selection_episodes", quick=2, tiny=2, minimum=1),
        Parameter("fresh_episodes", quick=2, tiny=2, minimum=1),
        Parameter("auc_budget", quick=1000, tiny=400, minimum=2),
        Parameter("held_out_episodes", quick=10, tiny=4, minimum=1),
        Parameter("grid", quick=4, tiny=3, minimum=1),
        Parameter("sensitivity_seeds", quick=10, tiny=10, minimum=MIN_BOOTSTRAP_RUNS,
                  maximum="runs", why="the sensitivity intervals need 10 of the runs' seeds"),
        Parameter("last", quick=10, tiny=5, minimum=1),
        Parameter("workers", tiny=1),
        Parameter("permutations", quick=2000, tiny=500, minimum=1),
        Parameter("resamples", quick=500, tiny=200, minimum=1),
    ),
))
"""The fourth study as fixed before its runs."""
