"""Reading stored results: `load` merges a run's tables from the store (training, greedy
evaluation, and the APC pass of a coverage config) into `RunTables`, restricted to the seeds
asked for, a missing seed an error."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from replication.experiment.config import CoverageConfig, TrainConfig
from replication.experiment.store import RunStore, read_parquet

__all__ = ["RunTables", "load"]


@dataclass(frozen=True)
class RunTables:
    """The merged tables of a stored run (coverage tables only when a coverage config was given)."""

    episodes: pd.DataFrame
    states: pd.DataFrame
    greedy: pd.DataFrame | None = None
    """The common greedy evaluation (None when the config has no greedy cadence)."""
    coverage: pd.DataFrame | None = None
    embeddings: pd.DataFrame | None = None


def load(root: str | Path, config: TrainConfig, coverage: CoverageConfig | None = None,
         seeds: list[int] | None = None) -> RunTables:
    """The merged tables of a stored run, restricted to `seeds` when given (a missing seed is an
    error, never a silently smaller table). A pooled reference needs the `seeds` it pooled."""
    from replication.experiment.measure import coverage_id

    store = RunStore.of(root, config)
    tables: dict[str, pd.DataFrame | None] = {}
    kinds = [("episodes", store.dir), ("states", store.dir), ("greedy", store.dir)]
    if coverage is not None:
        folder = store.coverage_dir(coverage_id(root, config, coverage, seeds))
        kinds += [("coverage", folder), ("embeddings", folder)]
    for kind, folder in kinds:
        path = folder / f"{kind}.parquet"
        if not path.exists():
            if kind in ("episodes", "states", "coverage"):
                raise FileNotFoundError(f"{path} is missing: run run_sweep first")
            tables[kind] = None
            continue
        frame = read_parquet(path)
        if seeds is not None:
            missing = sorted(set(seeds) - set(frame["seed"].unique()))
            if missing and kind != "embeddings":
                raise ValueError(f"{path} has no rows for seeds {missing}")
            frame = frame[frame["seed"].isin(seeds)].reset_index(drop=True)
        tables[kind] = frame
    return RunTables(**tables)
