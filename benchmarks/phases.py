"""Where a notebook's paper-scale time goes, by phase: ``python benchmarks/phases.py
--store NOTEBOOK=PATH [--store ...] [--profile-episodes 60] [--out FILE]``.

Two sources, each named in the table:

1. **The stores** of paper-scale runs (``NOTEBOOK=PATH``: a store a notebook's run filled, e.g.
   a clean worktree's ``data/runs``): every training chunk's recorded pool-task time, every
   coverage chunk's (per-batch t-SNE fits, or placements into reference maps) and every map
   fit's, summed; the notebook's own wall time from its executed copy (papermill's cell
   durations) leaves the rest: held-out rollouts, lattices, publishing, figures, pool starts.
   With 2 workers a phase's task seconds are core-seconds: about twice its wall time.
   A notebook whose store is not on this machine is listed by its long cells, not split.
2. **A profile of one training chunk of each kind** (cProfile, `PHASES`): a CartPole chunk of the
   fourth study's learner at its 1000 episodes (4 seeds) and a highway-env chunk of the fifth
   study's recipe (2 seeds, `--highway-steps`), their time split into the DQN update, acting, env steps (highway: the traffic
   simulation) and greedy evaluation. Each store's training seconds are split by its env's
   shares.

Every speed target is chosen from this table; the numbers are core-seconds of the runs named.
"""

from __future__ import annotations

import argparse
import cProfile
import functools
import json
import pstats
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

PHASES = (
    ("greedy evaluation", ("evaluate_snapshots",)),
    ("DQN update", ("learn@dqn",)),
    ("acting", ("act@dqn",)),
    ("env steps", ("step@tasks",)),
    ("state recording", ("on_step@lockstep", "_flush@lockstep")),
)
"""(phase, functions): a phase's time is the cumulative time of its functions (``name@file
fragment``), the first match of the call stack: greedy evaluation before the update it calls
no part of."""



def _cumulative(stats: pstats.Stats, pattern: str) -> float:
    name, _, where = pattern.partition("@")
    return sum(row[3] for (filename, _, func), row in stats.stats.items()
               if func == name and where in filename)


def profile_chunk(env: str, episodes: int, highway_steps: int = 4000) -> dict[str, float]:
    """Shares of one training chunk's time by `PHASES` (the rest: the loop itself)."""
    from replication.experiment.training import train_chunk
    from replication.studies import study_spec

    if env == "cartpole":
        config = replace(study_spec("policy_coverage").settings.train_config("coverage"),
                         episodes=episodes, k=max(1, episodes // 2))
        seeds = [900, 901, 902, 903]
    else:
        config = replace(study_spec("highway_budget").settings.train_config("coverage"),
                         env_steps=highway_steps, k_steps=highway_steps // 2,
                         eval_every_steps=highway_steps // 2)
        seeds = [900, 901]
    profiler = cProfile.Profile()
    with tempfile.TemporaryDirectory() as tmp:
        train_chunk([(replace(config, episodes=2, k=1), seeds[:1])], Path(tmp) / "warm")
        profiler.enable()  # compiled kernels are warm: their compile time is no phase's
        train_chunk([(config, seeds)], Path(tmp) / "profiled")
        profiler.disable()
    stats = pstats.Stats(profiler)
    total = max(row[3] for row in stats.stats.values())
    shares = {phase: sum(_cumulative(stats, p) for p in patterns) / total
              for phase, patterns in PHASES}
    shares["greedy evaluation"] = min(shares["greedy evaluation"], 1.0)
    shares["the loop and the rest"] = max(0.0, 1.0 - sum(shares.values()))
    return shares


def store_seconds(root: Path) -> dict[str, float]:
    """Core-seconds a store records: training, per-batch APC passes, reference passes, map fits."""
    out = {"training": 0.0, "per-batch t-SNE fits (APC passes)": 0.0,
           "reference-map placements (APC passes)": 0.0, "reference map fits": 0.0}
    jobs: dict[str, float] = {}
    for manifest in root.glob("*/*/*/chunks/*.json"):
        meta = json.loads(manifest.read_text())
        if "timing" in meta:
            jobs[meta["timing"]["job"]] = meta["timing"]["seconds"]
    out["training"] = sum(jobs.values())
    for pass_dir in root.glob("*/*/*/coverage/*"):
        modes = json.loads((pass_dir / "config.json").read_text())["coverage"]["modes"]
        key = ("per-batch t-SNE fits (APC passes)" if modes == ["per-batch"]
               else "reference-map placements (APC passes)")
        for manifest in (pass_dir / "chunks").glob("*.json"):
            out[key] += json.loads(manifest.read_text()).get("timing", {}).get("seconds", 0.0)
    for path in root.glob("*/reference/*/map.json"):
        out["reference map fits"] += json.loads(path.read_text()).get("seconds", 0.0)
    return out


def notebook_seconds(stem: str) -> float | None:
    """The notebook's latest recorded paper-scale wall time (``figures/reproduce_times.json``)."""
    row = _recorded().get(stem)
    return None if row is None else float(row["seconds"])


def _env_of(root: Path) -> str:
    return "highway" if (root / "highway").exists() else "cartpole"


def split_rows(stores: dict[str, Path], shares: dict[str, dict[str, float]]
               ) -> dict[str, tuple[dict[str, float], float, bool]]:
    """Per notebook: (its rows, its recorded cores x wall, whether they are split by phase)."""
    out = {}
    for stem in sorted(set(stores) | set(_recorded())):
        split = stem in stores
        rows, budget = _store_rows(stores[stem], stem, shares) if split else _cell_rows(stem)
        out[stem] = rows, budget, split
    return out


def table(rows: dict[str, tuple[dict[str, float], float, bool]]) -> str:
    """Rows per notebook: split by phase where its store is here, else its cells of >= 20 s."""
    lines = ["| notebook | phase | core-seconds | share of the notebook's recorded cores x wall |",
             "|---|---|---|---|"]
    for stem, (phases, budget, _) in rows.items():
        for phase, value in sorted(phases.items(), key=lambda kv: -kv[1]):
            lines.append(f"| `{stem}` | {phase} | {value:.0f} | {100 * value / budget:.1f} % |")
    total = _recorded_core_seconds()
    lines.append(f"| **all** | recorded wall time x 2 cores | **{total:.0f}** | "
                 f"{total / 120:.1f} min of 2 cores |")
    return "\n".join(lines) + "\n"


def distance(rows: dict[str, tuple[dict[str, float], float, bool]]) -> str:
    """How far the total is from the budget and the goal, and which phases hold it: each phase
    summed over the notebooks, with the total it would leave at zero cost. A notebook whose
    store records more work than its run's cores x wall (a resumed run) counts by that work."""
    from replication.tools.times import GOAL_MINUTES, TARGET_MINUTES

    recorded = _recorded_core_seconds()
    total = sum(max(budget, sum(parts.values())) for parts, budget, _ in rows.values())
    phases: dict[str, float] = {}
    for stem, (parts, _, split) in rows.items():
        for phase, value in parts.items():
            key = phase if split else "notebooks not split by phase (their stores are not here)"
            phases[key] = phases.get(key, 0.0) + value
    minutes = total / 120
    text = (f"\n**The distance.** The recorded total is {recorded / 120:.0f} min of 2 cores"
            + (f"; {minutes:.0f} min with each resumed notebook counted by the work its store "
               "records" if total > recorded else "") +
            f": {minutes / TARGET_MINUTES:.1f} times the {TARGET_MINUTES}-minute budget, "
            f"{minutes / GOAL_MINUTES:.1f} times the {GOAL_MINUTES}-minute goal. Each phase over "
            "every notebook, and the total if that phase cost nothing:\n\n"
            "| phase, all notebooks | core-seconds | share of the total | the total without it |\n"
            "|---|---|---|---|\n")
    for phase, value in sorted(phases.items(), key=lambda kv: -kv[1]):
        if value > 0:
            text += (f"| {phase} | {value:.0f} | {100 * value / total:.1f} % | "
                     f"{(total - value) / 120:.0f} min |\n")
    return text


def _recorded_core_seconds() -> float:
    """Every notebook's recorded wall time x 2 cores, summed."""
    return sum(2 * row["seconds"] for row in _recorded().values())


@functools.cache
def _recorded() -> dict[str, dict]:
    """Each notebook's latest recorded run (``figures/reproduce_times.json``), read once."""
    path = REPO / "figures" / "reproduce_times.json"
    return json.loads(path.read_text())["notebooks"] if path.exists() else {}


def _store_rows(root: Path, stem: str, shares: dict[str, dict[str, float]]):
    seconds, wall = store_seconds(root), notebook_seconds(stem)
    budget = 2 * wall if wall else sum(seconds.values())
    train = seconds.pop("training")
    rows = {f"training: {p}": train * s for p, s in shares[_env_of(root)].items()}
    rows.update(seconds)
    outside = budget - sum(rows.values())
    if outside < 0:  # chunks an earlier, interrupted run recorded and this one resumed
        rows["(the store records more than this run's cores x wall: it resumed an earlier "
             "run's chunks; shares are of the store's seconds)"] = 0.0
        return rows, sum(rows.values())
    rows["outside the store (rollouts, lattices, publishing, figures, idle cores)"] = outside
    return rows, budget


def _cell_rows(stem: str):
    """A notebook whose store is not here: its long cells (papermill's durations), not split."""
    record = _recorded()[stem]
    budget = 2 * record["seconds"]
    rows = {f"cell {c['cell']} ({c['section'][:48]}), not split: its store is not here":
            2 * c["seconds"] for c in record["cells"]}
    rows["the other cells"] = max(0.0, budget - sum(rows.values()))
    return rows, budget


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--store", action="append", default=[], metavar="NOTEBOOK=PATH",
                        help="a store a notebook's paper-scale run filled (repeatable)")
    parser.add_argument("--profile-episodes", type=int, default=1000,
                        help="episodes of the profiled CartPole chunk (the studies' 1000: its "
                             "greedy evaluations grow with the run)")
    parser.add_argument("--highway-steps", type=int, default=4000,
                        help="env steps of the profiled highway chunk")
    parser.add_argument("--out", help="also write the result to this file")
    args = parser.parse_args()
    stores = dict(item.split("=", 1) for item in args.store)
    stores = {stem: Path(path) for stem, path in stores.items()}
    from replication.experiment.provenance import run_header

    head = run_header("python benchmarks/phases.py " + " ".join(sys.argv[1:]))
    envs = ("cartpole", "highway")  # both: the training split of every study
    shares = {env: profile_chunk(env, args.profile_episodes, args.highway_steps)
              for env in envs}
    rows = split_rows(stores, shares)
    text = head + "\n" + table(rows) + distance(rows)
    text += "\nTraining split by the profile of one chunk per env:\n\n"
    text += "| env | phase of a training chunk | share |\n|---|---|---|\n"
    text += "".join(f"| {env} | {p} | {100 * s:.1f} % |\n" for env, parts in shares.items()
                    for p, s in parts.items())
    print(text, end="")
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
