"""How the learner study's runs train (notebook ``03_learners``): every learner's configs in
one sweep, chunked so that no core waits at a learner's end. The plan itself, the candidates
and the search criterion are `replication.analysis.learners`'."""

from __future__ import annotations

import math
import os
from pathlib import Path

from replication.experiment.config import TrainConfig
from replication.validation import check_int

__all__ = ["learner_chunk_size", "train_learners", "train_studies"]


def learner_chunk_size(learners: int, runs_per_learner: int, workers: int | None = None) -> int:
    """Runs per chunk when `learners` lockstep groups of `runs_per_learner` runs each share
    `workers` processes (default: the machine's cores): one chunk per learner when there are at
    least as many learners as workers, else each learner's runs split evenly over the workers:
    larger lockstep batches train faster per run. Chunking never changes a result."""
    for value, name in ((learners, "learners"), (runs_per_learner, "runs_per_learner")):
        check_int(value, name, minimum=1)
    workers = workers or os.cpu_count() or 1
    if learners >= workers:
        return runs_per_learner
    return math.ceil(runs_per_learner / math.ceil(workers / learners))


def train_learners(configs: dict[str, dict[str, TrainConfig]], seeds: list[int], root: str | Path,
                   workers: int | None = None) -> None:
    """Train every learner's configs (learner -> method -> `TrainConfig`) on `seeds` in one
    `run_sweep` (no APC), chunked by `learner_chunk_size`: the pool starts the next learner's
    chunk as soon as a worker is free instead of waiting at each learner's end."""
    from replication.experiment.engine import run_sweep

    per_learner = {len(by_method) for by_method in configs.values()}
    if len(per_learner) != 1:
        raise ValueError(f"every learner needs the same methods, got counts {sorted(per_learner)}")
    size = learner_chunk_size(len(configs), per_learner.pop() * len(seeds), workers)
    run_sweep([c for by_method in configs.values() for c in by_method.values()], seeds,
              coverage=None, root=root, workers=workers, chunk_size=size)


def train_studies(plan: list, configs: dict[str, dict[str, TrainConfig]], root: str | Path,
                  workers: int | None = None) -> None:
    """Train every study of `plan` (`configs`: study label -> method -> `TrainConfig`): studies
    with the same seeds and budget train together (`train_learners`), the others apart."""
    groups: dict[tuple, list] = {}
    for study in plan:
        groups.setdefault((study.runs, study.env_steps), []).append(study)
    for (runs, _), studies in groups.items():
        train_learners({s.label: configs[s.label] for s in studies}, list(range(runs)), root, workers)
