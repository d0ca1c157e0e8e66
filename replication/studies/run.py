"""Every study run the same way: train its methods on its seeds with its APC pass, then its
further measurements (`Study.measures`), then one row per seed of every endpoint.

A sample of seeds (``make verify``) runs the same code on those seeds alone and skips what needs
every seed (a map pooled over runs: `Measure.sample`, `Endpoint.pooled`); a seed's values do not
depend on the seeds trained beside it, so the sample reproduces the study's own numbers for them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from replication.studies.measures import trained_and_measured
from replication.studies.spec import Measured, Study

__all__ = ["run", "per_seed", "per_seed_columns"]


def run(study: Study, settings: Any, root: str | Path, workers: int | None = None,
        progress: bool = True, seeds: list[int] | None = None,
        chunk_size: int | None = None) -> Measured:
    """Train and measure `study` at `settings` (cached in the store at `root`): every method on
    every seed, or on `seeds` alone (a sample: the pooled measurements are then skipped).
    `chunk_size` runs train per chunk (default: one chunk per worker); any size gives the same
    bytes, and a smaller one loses less to an interruption, since only finished chunks are
    stored."""
    if chunk_size is not None and chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive number of runs, got {chunk_size}; "
                         "leave it out (or 0 in a notebook) for one chunk per worker")
    sample = seeds is not None
    chosen = sorted(int(s) for s in (settings.seeds if seeds is None else seeds))
    outside = sorted(set(chosen) - set(settings.seeds))
    if outside:
        raise ValueError(f"seeds {outside} are not seeds of study {study.name!r} "
                         f"({study.seeds_text(settings)})")
    configs = {m: settings.train_config(m) for m in study.methods}
    runs = trained_and_measured(configs, chosen, settings.coverage(), root, workers, progress,
                                chunk_size)
    measured = Measured(study, settings, chosen, configs, runs, {})
    for step in study.measures:
        if step.sample or not sample:
            measured.extra[step.name] = step.run(measured, root, workers, progress)
    return measured


def per_seed_columns(study: Study, pooled: bool = True) -> list[str]:
    """The per-seed file's columns: every endpoint with a per-seed value (but the pooled ones
    unless `pooled`), then `Study.extra_columns`."""
    return [e.key for e in study.endpoints
            if e.value is not None and (pooled or not e.pooled)] + list(study.extra_columns)


def per_seed(measured: Measured, pooled: bool = True) -> dict[str, pd.DataFrame]:
    """method -> one row per measured seed (index ``seed``), a column per `per_seed_columns`."""
    study = measured.study
    values = {e.key: e.value for e in study.endpoints if e.value is not None}
    values.update(study.extra_columns)
    columns = per_seed_columns(study, pooled)
    out = {}
    for method in study.methods:
        frame = pd.DataFrame({c: values[c](measured, method) for c in columns})
        out[method] = frame.reindex(measured.seeds).rename_axis("seed")
    return out
