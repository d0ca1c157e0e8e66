"""Learner variants for the reward question (notebook ``03_learners``): named DQN configurations,
the search for a "stable" learner on seeds that are never reported, and the study's plan.

Does the paper's reward gain depend on the learner? Our classic DQN peaks near episode 250 and
then partly collapses, so the verdict "the reward gain does not replicate" could be a property of
that learner. The study compares the start methods under several learners; which learner counts
as *stable* is decided beforehand by `search`, on `TUNING_SEEDS` and the baseline method only,
by the criterion `late_greedy` (`CRITERION`, stated before any run). It rewards a learner that gets good *and stays good*. The reported comparison then uses seeds
0, 1, ... and never looks at the tuning seeds again.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np
import pandas as pd

from replication.experiment.config import NO_EPISODE_LIMIT, TrainConfig
from replication.dqn import DQNConfig
from replication.envs.registry import ZOO_STEPS, zoo_dqn

__all__ = ["TUNING_SEEDS", "CRITERION", "tuning_seeds", "comparisons", "STEP_BUDGET", "candidates",
           "grid", "late_greedy", "search_table",
           "LearnerArm", "study_plan", 
           "NO_EPISODE_LIMIT"]

TUNING_SEEDS = tuple(range(1000, 1010))
"""Seeds of the search (never reported): disjoint from the reported seeds 0-49."""

CRITERION = ("the mean, over the tuning seeds, of each seed's mean greedy return (common "
             "protocol, `replication.envs.greedy`) over the snapshots taken in the second half of "
             "its env-step budget; the candidate with the highest value wins (ties: the first in "
             "`candidates` order)")
"""What makes a learner *stable* (`late_greedy`, `search_table`), fixed before any run."""


def tuning_seeds(runs: int) -> list[int]:
    """The first `runs` search seeds: `TUNING_SEEDS` continued past its end when more are asked."""
    return list(range(TUNING_SEEDS[0], TUNING_SEEDS[0] + runs))


def comparisons(methods: Sequence[str]) -> tuple[tuple[str, str], ...]:
    """The study's (treatment, control) pairs for `methods` (baseline first): each method
    against the baseline, and coverage against uniform when both are studied."""
    pairs = [(m, "baseline") for m in methods[1:]]
    return tuple(pairs + [("coverage", "uniform")] * ("coverage" in methods and "uniform" in methods))

STEP_BUDGET = 100_000
"""Env steps per seed of the step-budget runs: about 60 % of what 1000 episodes of the classic
DQN take (161k, `benchmarks/dqn_result.md`), well past its peak near episode 250, and twice the
zoo's CartPole budget (`replication.envs.registry.ZOO_STEPS`)."""


def candidates() -> dict[str, DQNConfig]:
    """The search's candidates: the classic DQN and its stabilized variants (each option off by
    default in `DQNConfig`). Polyak: tau 0.01 every 4 steps, a target that trails the online
    network by about 400 steps, close to the classic hard copy every 500; the learning rate
    decays linearly to a tenth over the step budget."""
    classic = DQNConfig()
    polyak = {"tau": 0.01, "target_update_interval": 4}
    decay = {"learning_rate_final": classic.learning_rate / 10,
             "learning_rate_steps": STEP_BUDGET}
    return {
        "classic": classic,
        "double": replace(classic, double_q=True),
        "double+polyak": replace(classic, double_q=True, **polyak),
        "double+lr-decay": replace(classic, double_q=True, **decay),
        "double+polyak+lr-decay": replace(classic, double_q=True, **polyak, **decay),
    }


def grid() -> dict[str, DQNConfig]:
    """A small grid around the classic DQN: learning rate halved and doubled, target update
    interval a fifth and four times as long."""
    classic = DQNConfig()
    return {"lr 5e-4": replace(classic, learning_rate=5e-4),
            "lr 2e-3": replace(classic, learning_rate=2e-3),
            "target 100": replace(classic, target_update_interval=100),
            "target 2000": replace(classic, target_update_interval=2000)}


def late_greedy(greedy: pd.DataFrame, budget: int) -> pd.Series:
    """Per seed: the mean greedy return over its snapshots taken at or after half of `budget`
    env steps (the search criterion, per seed)."""
    late = greedy[greedy["steps"] >= budget / 2]
    if late.empty:
        raise ValueError(f"no greedy snapshot at or after {budget // 2} env steps")
    return late.groupby("seed")["return"].mean()


def search_table(greedy_by_candidate: dict[str, pd.DataFrame], budget: int) -> pd.DataFrame:
    """One row per candidate: the criterion (mean of `late_greedy` over seeds), its standard
    error and the seeds; sorted best first (stable: ties keep `candidates` order), with
    ``chosen`` marking the winner."""
    rows = []
    for name, greedy in greedy_by_candidate.items():
        per_seed = late_greedy(greedy, budget)
        rows.append({"candidate": name, "criterion": float(per_seed.mean()),
                     "standard error": float(per_seed.std(ddof=1) / np.sqrt(len(per_seed))),
                     "seeds": len(per_seed)})
    table = pd.DataFrame(rows).sort_values("criterion", ascending=False, kind="stable")
    table["chosen"] = np.arange(len(table)) == 0
    return table.reset_index(drop=True)


@dataclass(frozen=True)
class LearnerArm:
    """One learner configuration of the sensitivity study."""

    label: str
    """Name in tables and the forest plot."""
    dqn: DQNConfig
    """The learner."""
    env_steps: int | None
    """Env-step budget per seed (None: the paper's 1000 episodes)."""
    runs: int
    """Seeds per method (0 .. runs - 1)."""


    def train_config(self, method: str, *, episodes: int, eval_every: int,
                     step_eval_every: int) -> TrainConfig:
        """The `TrainConfig` of `method` under this learner: `episodes` episodes, or
        `env_steps` with an episode count that never binds."""
        if self.env_steps is None:
            return TrainConfig(method=method, episodes=episodes, eval_every=eval_every, dqn=self.dqn)
        return TrainConfig(method=method, episodes=NO_EPISODE_LIMIT, env_steps=self.env_steps,
                           eval_every=step_eval_every, dqn=self.dqn)


def study_plan(stable: str, *, paper_runs: int, main_runs: int, grid_runs: int,
               step_budget: int = STEP_BUDGET, zoo_steps: int = ZOO_STEPS["cartpole"],
               grid_points: Sequence[str] | None = None) -> list[LearnerArm]:
    """The study: the classic DQN on the paper's episodes (the runs of ``01_cartpole``), the
    classic and the `stable` candidate on `step_budget` env steps (`main_runs` seeds each), the
    zoo preset on its own budget (`zoo_steps`, the zoo's 5e4) and the points `grid_points` of the
    `grid` (default: all of them) on `step_budget` (`grid_runs` each)."""
    options, points = candidates(), grid()
    if stable not in options:
        raise ValueError(f"unknown candidate {stable!r}: choose one of {sorted(options)}")
    chosen = list(points) if grid_points is None else list(grid_points)
    unknown = [name for name in chosen if name not in points]
    if unknown or len(set(chosen)) != len(chosen):
        raise ValueError(f"grid_points must be distinct names among {list(points)}, got {chosen}")
    plan = [LearnerArm("classic, paper episodes", DQNConfig(), None, paper_runs),
            LearnerArm("classic", DQNConfig(), step_budget, main_runs)]
    if stable != "classic":
        plan.append(LearnerArm(f"stable: {stable}", options[stable], step_budget, main_runs))
    plan.append(LearnerArm("zoo preset", zoo_dqn("cartpole"), zoo_steps, grid_runs))
    plan += [LearnerArm(name, points[name], step_budget, grid_runs) for name in chosen]
    return plan
