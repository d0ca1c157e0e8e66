"""The learner of the fourth study, chosen before its runs by a stated stability criterion on
tuning seeds that no study reports (`tune`, `CRITERION`).

The second study's learner (Double DQN, chosen by ``03_learners``' search for the best late
greedy return) still collapses: its baseline's final network has a median greedy return of 89.
Here the criterion is about the network a run ends with: a candidate is stable when its final
network's greedy return reaches CartPole's solved level in most tuning runs.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pandas as pd

from replication.analysis.learners import candidates
from replication.dqn import DQNConfig
from replication.envs.registry import zoo_dqn
from replication.experiment.config import TrainConfig
from replication.experiment.engine import run_sweep
from replication.experiment.results import load

__all__ = ["TUNING_SEEDS", "SOLVED", "SHARE", "CRITERION", "CANDIDATES", "EXCLUDED",
           "zoo_candidate", "tuning_config", "tune", "choose", "choice_markdown", "main"]

TUNING_SEEDS = tuple(range(1010, 1020))
"""Seeds of the choice, never reported and used by nothing else (``03_learners``' search used
1000-1009)."""

SOLVED = 475.0
"""CartPole-v1's reward threshold."""

SHARE = 0.8
"""The share of tuning runs whose final network must reach `SOLVED`."""

CRITERION = ("a candidate is stable when its final network's mean greedy return over 20 "
             "episodes from CartPole's default starts is at least 475 in at least 80 % of the "
             "10 tuning runs (baseline method, 1000 episodes, seeds 1010-1019); the first "
             "stable candidate in `CANDIDATES` order is chosen; if none is stable, the one with "
             "the largest share of such runs (ties: the higher median final greedy return), "
             "named as such")
"""The stability criterion, stated before any tuning run."""


CANDIDATES = candidates()
"""The DQN variants tried, in the order the criterion reads them
(`replication.analysis.learners.candidates`)."""

EXCLUDED = {
    "zoo recipe": "the stable-baselines3 zoo's CartPole recipe (256 x 256 network, 128 gradient "
                  "steps every 256 env steps: 0.5 updates of 67,842 weights per env step, "
                  "against 0.25 of 4,610 for the others, about 29 times the arithmetic) would "
                  "make the fourth study's 250 runs of 1000 episodes take days on 2 cores, "
                  "against its budget of an hour. It was taken out while its tuning runs were "
                  "still training and none of its results existed, but after the other five's "
                  "results were seen: none met the criterion, so it would have decided the "
                  "choice",
    "PPO": "stable-baselines3's PPO: the studies' greedy evaluation plays a DQN's Q-networks and "
           "no lockstep PPO learner is registered here; not tried",
}
"""Candidates named by the fourth study's issue and not tried, each with its reason."""


def zoo_candidate() -> DQNConfig:
    """The excluded zoo recipe, with the classic exploration schedule (its own is tied to its
    5e4-step budget): what `EXCLUDED` names."""
    return replace(zoo_dqn("cartpole"), exploration_steps=DQNConfig().exploration_steps)


def tuning_config(dqn: DQNConfig) -> TrainConfig:
    """A tuning run: the baseline under `dqn`, 1000 episodes, one greedy evaluation of 20
    episodes at the end."""
    return TrainConfig(method="baseline", episodes=1000, eval_every=1000, eval_episodes=20,
                       dqn=dqn)


def tune(root: str | Path, workers: int | None = None, progress: bool = True) -> pd.DataFrame:
    """Every candidate's tuning runs (cached in the store at `root`): one row per candidate and
    seed, its final network's mean greedy return."""
    configs = {name: tuning_config(dqn) for name, dqn in CANDIDATES.items()}
    run_sweep(configs.values(), TUNING_SEEDS, coverage=None, root=root, workers=workers,
              progress=progress)
    rows = []
    for name, config in configs.items():
        greedy = load(root, config, seeds=list(TUNING_SEEDS)).greedy
        final = greedy[greedy["episode"] == greedy.groupby("seed")["episode"].transform("max")]
        for seed, value in final.groupby("seed")["return"].mean().items():
            rows.append({"candidate": name, "seed": int(seed), "final_greedy": float(value)})
    return pd.DataFrame(rows)


def choose(table: pd.DataFrame) -> tuple[str, bool, pd.DataFrame]:
    """The chosen candidate, whether it meets the criterion, and the summary per candidate
    (share of runs at `SOLVED`, median final greedy return), in `CANDIDATES` order."""
    summary = (table.assign(solved=table["final_greedy"] >= SOLVED)
               .groupby("candidate", sort=False)
               .agg(share=("solved", "mean"), median=("final_greedy", "median"),
                    runs=("seed", "size"))
               .reindex(list(CANDIDATES)).reset_index())
    stable = summary[summary["share"] >= SHARE]
    if len(stable):
        return str(stable.iloc[0]["candidate"]), True, summary
    best = summary.sort_values(["share", "median"], ascending=False, kind="stable").iloc[0]
    return str(best["candidate"]), False, summary


def choice_markdown(table: pd.DataFrame) -> str:
    """The tuning table and the choice, with the criterion."""
    chosen, stable, summary = choose(table)
    lines = ["| candidate | runs | final network at 475 or above | median final greedy return |",
             "|---|---|---|---|"]
    lines += [f"| {r['candidate']} | {r['runs']} | {100 * r['share']:.0f} % | {r['median']:.1f} |"
              for _, r in summary.iterrows()]
    verdict = (f"**Chosen: {chosen}**, the first candidate that meets the criterion." if stable
               else f"**No candidate meets the criterion; chosen: {chosen}, the best by it** "
                    "(the largest share of runs at 475, then the higher median).")
    left = " ".join(f"Not a candidate: {name}, {why}." for name, why in EXCLUDED.items())
    return ("\n".join(lines) + f"\n\nCriterion (stated before the tuning runs): {CRITERION}. "
            + verdict + f" {left}\n")


def main(argv: list[str] | None = None) -> int:
    """``python -m replication.studies.tuning``: run (or reuse) the tuning runs in the store and
    write the table and the choice beside the fourth study's evidence (``tuning.md``, with the
    per-run values in ``tuning.csv``)."""
    import argparse

    from replication.experiment.paths import FIGURES, store_root
    from replication.experiment.provenance import atomic_write

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--store", default=str(store_root()), help="the run store")
    parser.add_argument("--figures", default=str(FIGURES), help="the figures folder")
    parser.add_argument("--workers", type=int, default=None, help="processes (default: all)")
    args = parser.parse_args(argv)
    table = tune(args.store, workers=args.workers)
    here = Path(args.figures) / "studies" / "policy_coverage"
    here.mkdir(parents=True, exist_ok=True)
    atomic_write(here / "tuning.csv", lambda tmp: table.to_csv(tmp, index=False,
                                                               lineterminator="\n"))
    text = choice_markdown(table)
    atomic_write(here / "tuning.md", lambda tmp: Path(tmp).write_text(text))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
