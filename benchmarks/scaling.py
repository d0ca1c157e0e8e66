"""How a sweep scales with workers, predicted from the times its store records, and checked:
``python benchmarks/scaling.py [--store PATH] [--validate] [--out FILE]``.

Every training and coverage chunk's manifest records the wall time of the pool task that wrote it
and the task's id (`replication.experiment.training.train_chunk`, `measure_chunk`); every
reference map's ``map.json`` its fit time. From those, `task_costs` gives each run's cost: its
training chunk's time shared over the chunk's runs by their env steps, and its share of each
coverage pass; `predict` replays the engine's schedule for W workers by list scheduling: the
reference fits first, the training of each lockstep group split into W chunks as
`replication.experiment.engine.run_sweep` splits it, a run's measuring ready when its chunk is
done and the fits are (a pooled map's pass when all training is), each free worker taking the
earliest ready task. The floor is the critical path: the longest chain of a run's training and
measuring, with one run per chunk.

``--validate`` runs a small CartPole sweep from an empty store with 1 and with 2 workers on this
machine, predicts each wall time from both runs' stores (plus `startup`, the measured start of a
spawned pool), and prints predicted / measured.

``--study NAME --pilot-seeds 900,901`` predicts a registered study before its runs: its own path
(`replication.studies.run.run`) at its fixed settings on a few pilot seeds (never the study's),
into an empty store, on 2 workers; each method's pilot runs' recorded costs stand for every one
of the study's seeds of that method (`scaled`); the prediction is the schedule of those.
"""

from __future__ import annotations

import argparse
import heapq
import json
import math
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

WORKERS = (1, 2, 4, 8, 16, 64)


@dataclass
class Costs:
    """Per run (a run dir and seed): training seconds; per coverage pass: measuring seconds per
    run and whether it waits for all training (a pooled map); the fits' seconds; and which runs
    train in one lockstep group."""

    train: dict[tuple[str, int], float] = field(default_factory=dict)
    measure: dict[str, dict[tuple[str, int], float]] = field(default_factory=dict)
    pooled: dict[str, float] = field(default_factory=dict)
    """pooled pass -> the seconds the sweep's own process spent fitting its map (after all
    training, before its measuring: each pooled pass is its own sweep, one after another)."""
    fits: list[float] = field(default_factory=list)
    groups: list[list[tuple[str, int]]] = field(default_factory=list)
    steps: dict[tuple[str, int], float] = field(default_factory=dict)


def _manifests(folder: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))] if folder.exists() else []


def task_costs(root: Path) -> Costs:
    """Each run's recorded costs in the store at `root` (chunks without timing are refused)."""
    costs, jobs, maps = Costs(), {}, {}
    for path in sorted(root.glob("*/reference/*/map.json")):
        meta = json.loads(path.read_text())
        if meta["key"].get("reference") == "pooled":
            maps[(meta["key"]["seed"], meta["key"]["states"])] = meta.get("seconds", 0.0)
        else:
            costs.fits.append(meta.get("seconds", 0.0))
    for run_dir in sorted(p.parent for p in root.glob("*/*/*/config.json")):
        steps = pd.read_parquet(run_dir / "episodes.parquet").groupby("seed")["length"].sum()
        for meta in _manifests(run_dir / "chunks"):
            if "timing" not in meta:
                raise ValueError(f"{run_dir}/chunks: a chunk without timing (written before the "
                                 "store recorded it): rerun the sweep into an empty store")
            job = jobs.setdefault(meta["timing"]["job"], {"seconds": meta["timing"]["seconds"],
                                                          "runs": []})
            job["runs"] += [(str(run_dir), int(s)) for s in meta["seeds"]]
        for pass_dir in sorted((run_dir / "coverage").glob("*")):
            config = json.loads((pass_dir / "config.json").read_text())["coverage"]
            if config["reference"] == "pooled":
                costs.pooled[pass_dir.name] = maps.get(
                    (config["reference_seed"], config["reference_states"]), 0.0)
            per_run = costs.measure.setdefault(pass_dir.name, {})
            for meta in _manifests(pass_dir / "chunks"):
                for s in meta["seeds"]:
                    per_run[(str(run_dir), int(s))] = meta["timing"]["seconds"] / len(meta["seeds"])
        costs.steps.update({(str(run_dir), int(s)): float(n) for s, n in steps.items()})
    for job in jobs.values():
        total = sum(costs.steps[r] for r in job["runs"])
        for r in job["runs"]:
            costs.train[r] = job["seconds"] * costs.steps[r] / total
        costs.groups.append(job["runs"])
    costs.groups = _merged_groups(costs.groups)
    return costs


def _merged_groups(groups: list[list]) -> list[list]:
    """Runs that ever trained in one task belong to one lockstep group."""
    merged: list[set] = []
    for runs in groups:
        touching = [g for g in merged if g & set(runs)]
        union = set(runs).union(*touching)
        merged = [g for g in merged if g not in touching] + [union]
    return [sorted(g) for g in merged]


def _interleaved(runs: list[tuple[str, int]]) -> list[tuple[str, int]]:
    """The runs in the order `replication.experiment.planning.split` cuts them: by each seed's
    rank within its run's config, so that every chunk holds a share of every method."""
    dirs = sorted({d for d, _ in runs})
    by_dir = {d: sorted(s for e, s in runs if e == d) for d in dirs}
    return [r for _, _, r in sorted(((2 * i + 1) / (2 * len(by_dir[d])), dirs.index(d), (d, s))
                                    for d in dirs for i, s in enumerate(by_dir[d]))]


def predict(costs: Costs, workers: int) -> float:
    """The makespan of the engine's schedule on `workers` workers (list scheduling)."""
    tasks: list[tuple[str, float, tuple]] = [("fit", s, ()) for s in costs.fits]
    for runs in costs.groups:
        runs = _interleaved(runs)
        size = max(1, math.ceil(len(runs) / workers))
        for start in range(0, len(runs), size):
            chunk = tuple(runs[start:start + size])
            tasks.append(("train", sum(costs.train[r] for r in chunk), chunk))
    free = [0.0] * workers
    done_at: dict = {}
    fits_done = 0.0
    for kind, seconds, chunk in tasks:  # fits and training, in submission order
        start = heapq.heappop(free)
        heapq.heappush(free, start + seconds)
        if kind == "fit":
            fits_done = max(fits_done, start + seconds)
        for r in chunk:
            done_at[r] = start + seconds
    ready = sorted((max(done_at[r], fits_done), s) for name, per_run in costs.measure.items()
                   if name not in costs.pooled for r, s in per_run.items())
    for at, seconds in ready:
        start = max(heapq.heappop(free), at)
        heapq.heappush(free, start + seconds)
    end = max(free)
    for name, fit in costs.pooled.items():  # one sweep each, after the training's
        free = [end + fit] * workers
        for seconds in costs.measure[name].values():
            heapq.heappush(free, heapq.heappop(free) + seconds)
        end = max(free)
    return end


def critical_path(costs: Costs) -> float:
    """The floor of any worker count: the longest training-then-measuring chain of one run."""
    fits = max(costs.fits, default=0.0)
    chains = [max(costs.train[r], fits) + s for name, per_run in costs.measure.items()
              if name not in costs.pooled for r, s in per_run.items()]
    first = max(chains + [fits, max(costs.train.values(), default=0.0)])
    return first + sum(fit + max(costs.measure[name].values(), default=0.0)
                       for name, fit in costs.pooled.items())


def startup(workers: int) -> float:
    """Seconds until a fresh spawned pool of `workers` processes has imported the engine in each
    (what a sweep pays before its first task; none in process, at one worker)."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    if workers == 1:
        return 0.0
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        list(pool.map(_import_engine, [0.5] * workers))  # a task each (the sleep spreads them)
    return time.perf_counter() - start - 0.5


def _import_engine(then_sleep: float) -> None:
    import replication.experiment.engine  # noqa: F401  (a worker's first task imports it)

    time.sleep(then_sleep)


def _small_sweep(root: Path, workers: int) -> float:
    from replication.dqn import DQNConfig
    from replication.experiment.config import CoverageConfig, TrainConfig
    from replication.experiment.engine import run_sweep

    dqn = DQNConfig(hidden=(32, 32), learning_starts=200)
    configs = [TrainConfig(method=m, episodes=400, k=100, states_per_batch=500, dqn=dqn,
                           eval_every=100) for m in ("baseline", "coverage", "uniform")]
    coverage = CoverageConfig(reference_states=1000, per_batch_fit_states=200)
    start = time.perf_counter()
    run_sweep(configs, range(8), coverage=coverage, root=root, workers=workers, progress=False)
    return time.perf_counter() - start


def validate() -> tuple[list[dict], Costs]:
    """Measured and predicted wall times of the small sweep at 1 and 2 workers, and the task
    costs recorded by the 2-worker run."""
    with tempfile.TemporaryDirectory() as tmp:
        measured = {w: _small_sweep(Path(tmp) / f"w{w}", w) for w in (1, 2)}
        costs = {w: task_costs(Path(tmp) / f"w{w}") for w in (1, 2)}
    overhead = {w: startup(w) for w in (1, 2)}
    return [{"workers": w, "measured": measured[w], "from": other,
             "predicted": predict(costs[other], w) + overhead[w]}
            for w in (1, 2) for other in (1, 2)], costs[2]


def scaled(costs: Costs, seeds: list[int], subsets: dict[str, list[int]] | None = None) -> Costs:
    """`costs` of pilot runs with each run dir's mean costs standing for every one of `seeds`
    (a run dir of `subsets`: for its own seeds, a study's sensitivity grid): training, steps and
    every pass's measuring per run, all runs one lockstep group."""
    def per_dir(values: dict) -> dict:
        out: dict = {}
        for (run_dir, _), value in values.items():
            out.setdefault(run_dir, []).append(value)
        return {d: sum(v) / len(v) for d, v in out.items()}

    train, steps = per_dir(costs.train), per_dir(costs.steps)
    runs = [(d, s) for d in sorted(train) for s in (subsets or {}).get(d, seeds)]
    out = Costs(fits=list(costs.fits), pooled=dict(costs.pooled), groups=[runs])
    out.train = {r: train[r[0]] for r in runs}
    out.steps = {r: steps[r[0]] for r in runs}
    out.measure = {name: {r: per_dir(per_run)[r[0]] for r in runs if r[0] in per_dir(per_run)}
                   for name, per_run in costs.measure.items()}
    return out


def _grid_runs(study, settings, root: Path) -> dict[str, list[int]]:
    """The pilot's run dirs that are not one of the study's methods' runs (its sensitivity
    grid's), each standing for the study's first ``sensitivity_seeds`` seeds."""
    from replication.experiment.store import RunStore

    if not hasattr(study.settings, "sensitivity_seeds"):
        return {}
    main = {str(RunStore.of(root, settings.train_config(m)).dir) for m in study.methods}
    grid = list(study.seeds[:study.settings.sensitivity_seeds])
    return {str(p.parent): grid for p in root.glob("*/*/*/config.json")
            if str(p.parent) not in main}


def pilot(study_name: str, pilot_seeds: list[int], workers: int = 2) -> tuple[str, float]:
    """The prediction table of study `study_name` from its path run on `pilot_seeds`, and the
    pilot's own wall time."""
    import dataclasses

    from replication.studies import study_spec
    from replication.studies.run import run

    study = study_spec(study_name)
    if set(pilot_seeds) & set(study.seeds):
        raise SystemExit(f"--pilot-seeds {pilot_seeds} overlap the study's own seeds")
    grid = {"sensitivity_seeds": len(pilot_seeds)} if hasattr(study.settings,
                                                              "sensitivity_seeds") else {}
    settings = dataclasses.replace(study.settings, seeds=tuple(pilot_seeds), **grid)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        run(study, settings, Path(tmp), workers=workers, progress=False)
        wall = time.perf_counter() - start
        costs = scaled(task_costs(Path(tmp)), list(study.seeds),
                       _grid_runs(study, settings, Path(tmp)))
    return prediction_table(costs, startup(2)), wall


def prediction_table(costs: Costs, pool_start: float = 0.0) -> str:
    """Predicted wall time per worker count of `WORKERS` and the critical path."""
    text = "| workers | predicted wall time (s) |\n|---|---|\n"
    text += "".join(f"| {w} | {predict(costs, w) + (pool_start if w > 1 else 0.0):.1f} |\n"
                    for w in WORKERS)
    return text + (f"\nCritical path (the floor at any worker count, one run per chunk): "
                   f"{critical_path(costs):.1f} s.\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--store", type=Path, help="a store whose sweep to predict")
    parser.add_argument("--validate", action="store_true", help="measure at 1 and 2 workers")
    parser.add_argument("--out", type=Path, help="also write the tables to this file")
    parser.add_argument("--study", help="a registered study to predict from a pilot")
    parser.add_argument("--pilot-seeds", default="900,901",
                        help="the pilot's seeds, none of the study's (default 900,901)")
    args = parser.parse_args()
    from replication.experiment.provenance import run_header

    text = run_header(" ".join(["python benchmarks/scaling.py", *sys.argv[1:]])) + "\n"
    if args.study:
        seeds = [int(s) for s in args.pilot_seeds.split(",")]
        table, wall = pilot(args.study, seeds)
        text += (f"Study `{args.study}` predicted before its runs from a pilot of its own path at "
                 f"its fixed settings on seeds {args.pilot_seeds} (not the study's), every method, "
                 f"2 workers, empty store ({wall:.0f} s): each method's pilot costs stand for "
                 "each of the study's seeds (`python benchmarks/scaling.py --study "
                 f"{args.study}`). Small pilots train fewer seeds side by side than the study's "
                 "chunks, so the prediction is an upper estimate of training.\n\n" + table)
    if args.validate:
        rows, recorded = validate()
        text += ("| workers | measured (s) | predicted from the store of the run with | "
                 "predicted (s) | predicted / measured |\n|---|---|---|---|---|\n")
        text += "".join(f"| {r['workers']} | {r['measured']:.1f} | {r['from']} worker(s) | "
                        f"{r['predicted']:.1f} | {r['predicted'] / r['measured']:.2f} |\n"
                        for r in rows)
        text += ("\nThe small sweep: CartPole, baseline, coverage and uniform, 8 seeds each, "
                 "400 episodes, per-batch and reference APC, from an empty store "
                 "(`python benchmarks/scaling.py --validate`). A prediction is the list "
                 "schedule of the recorded task times plus the measured start of a spawned pool "
                 "(`startup`: none at one worker, which trains in process).\n")
        text += ("\nThe same sweep on more workers, predicted from the task times the 2-worker "
                 "run recorded (plus the measured pool start):\n\n"
                 + prediction_table(recorded, startup(2)))
    if args.store:
        text += (f"\nReplayed from the task times recorded in `{args.store}` (`python "
                 f"benchmarks/scaling.py --store {args.store}`): the engine's schedule of those "
                 "tasks on each worker count.\n\n" + prediction_table(task_costs(args.store)))
    print(text, end="")
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
