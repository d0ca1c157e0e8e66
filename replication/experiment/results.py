"""Reading stored results: `load` merges a run's tables from the store (training, greedy
evaluation, and the APC pass of a coverage config) into `RunTables`, restricted to the seeds
asked for, a missing seed an error; `load_folder` reads them from the folder a run printed."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from replication.experiment.config import CoverageConfig, TrainConfig
from replication.experiment.store import RunStore, read_parquet

__all__ = ["RunTables", "load", "load_coverage", "load_folder"]


@dataclass(frozen=True)
class RunTables:
    """The merged tables of a stored run (coverage tables only when a coverage config was given).

    Example:

        >>> import tempfile
        >>> from replication.dqn import DQNConfig
        >>> from replication.experiment.config import TrainConfig
        >>> from replication.experiment.engine import run_config
        >>> from replication.experiment.results import load
        >>> config = TrainConfig(method="uniform", episodes=6, k=3, states_per_batch=50, eval_every=0, dqn=DQNConfig(learning_starts=20))
        >>> root = tempfile.mkdtemp()
        >>> _ = run_config(config, [0, 1], coverage=None, root=root, workers=1, progress=False)
        >>> tables = load(root, config)  # a RunTables
        >>> sorted(int(s) for s in tables.episodes["seed"].unique()), tables.coverage is None
        ([0, 1], True)
    """

    episodes: pd.DataFrame
    states: pd.DataFrame
    greedy: pd.DataFrame | None = None
    """The common greedy evaluation (None when the config has no greedy cadence)."""
    coverage: pd.DataFrame | None = None
    embeddings: pd.DataFrame | None = None


def load(root: str | Path, config: TrainConfig, coverage: CoverageConfig | None = None,
         seeds: list[int] | None = None) -> RunTables:
    """The merged tables of a stored run, restricted to `seeds` when given (a missing seed is an
    error, never a silently smaller table). A pooled reference needs the `seeds` it pooled.

    Example:

        >>> import tempfile
        >>> from replication.dqn import DQNConfig
        >>> from replication.experiment.config import TrainConfig
        >>> from replication.experiment.engine import run_config
        >>> from replication.experiment.results import load
        >>> config = TrainConfig(episodes=6, k=3, states_per_batch=50, eval_every=0, dqn=DQNConfig(learning_starts=20))
        >>> root = tempfile.mkdtemp()
        >>> _ = run_config(config, [0, 1], coverage=None, root=root, workers=1, progress=False)
        >>> len(load(root, config, seeds=[1]).episodes)  # seed 1's 6 episodes
        6
    """
    from replication.experiment.measure import coverage_id

    store = RunStore.of(root, config)
    measured = (None if coverage is None
                else store.coverage_dir(coverage_id(root, config, coverage, seeds)))
    return _tables(store.dir, measured, seeds)


def load_coverage(root: str | Path, config: TrainConfig, coverage: CoverageConfig,
                  seeds: list[int] | None = None) -> pd.DataFrame:
    """`load(...).coverage` alone: the APC table of a stored run under `coverage`, without
    reading its training tables (a balanced map's pass needs nothing else).

    Example:

        >>> import tempfile
        >>> from replication.dqn import DQNConfig
        >>> from replication.experiment.config import CoverageConfig, TrainConfig
        >>> from replication.experiment.engine import run_config
        >>> from replication.experiment.results import load_coverage
        >>> config = TrainConfig(episodes=6, k=3, states_per_batch=50, eval_every=0, dqn=DQNConfig(learning_starts=20))
        >>> coverage = CoverageConfig(modes=("per-batch",), per_batch_fit_states=40, embedding_seeds=())
        >>> root = tempfile.mkdtemp()
        >>> _ = run_config(config, [0], coverage=coverage, root=root, workers=1, progress=False)
        >>> list(load_coverage(root, config, coverage)["episode"])  # APC after each batch of 3 episodes
        [3, 6]
    """
    from replication.experiment.measure import coverage_id

    folder = RunStore.of(root, config).coverage_dir(coverage_id(root, config, coverage, seeds))
    return _read(folder / "coverage.parquet", "coverage", seeds)


def load_folder(folder: str | Path, seeds: list[int] | None = None) -> RunTables:
    """The tables of the stored run in `folder`, as `python -m replication run` names it: a run's
    folder (``<store>/<env>/<method>/<config hash>``: its training tables) or one of its APC
    passes (``.../coverage/<id>``: the training tables and that pass's). No config needed: the
    folder is the result of one.

    Example:

        >>> import tempfile
        >>> from replication.dqn import DQNConfig
        >>> from replication.experiment.config import TrainConfig
        >>> from replication.experiment.engine import run_config
        >>> from replication.experiment.results import load_folder
        >>> config = TrainConfig(episodes=6, k=3, states_per_batch=50, eval_every=0, dqn=DQNConfig(learning_starts=20))
        >>> folder = run_config(config, [0], coverage=None, root=tempfile.mkdtemp(), workers=1, progress=False)
        >>> len(load_folder(folder).episodes)  # the folder the CLI prints, no config needed
        6
    """
    folder = Path(folder)
    run = folder.parent.parent if folder.parent.name == "coverage" else folder
    for where in {run, folder}:
        if not (where / "config.json").is_file():
            raise FileNotFoundError(f"{where} holds no config.json: not a stored run's folder "
                                    "(give one that `python -m replication run` printed)")
    return _tables(run, None if folder == run else folder, seeds)


def _tables(run: Path, measured: Path | None, seeds: list[int] | None) -> RunTables:
    """The training tables of the run folder `run`, and those of its APC pass in `measured`
    unless None."""
    kinds = {"episodes": run, "states": run, "greedy": run}
    if measured is not None:
        kinds |= {"coverage": measured, "embeddings": measured}
    return RunTables(**{kind: _read(where / f"{kind}.parquet", kind, seeds)
                        for kind, where in kinds.items()})


def _read(path: Path, kind: str, seeds: list[int] | None) -> pd.DataFrame | None:
    """A merged table restricted to `seeds` (a missing seed is an error, but in the optional
    embeddings); None for a missing optional table (greedy, embeddings)."""
    if not path.exists():
        if kind in ("episodes", "states", "coverage"):
            raise FileNotFoundError(f"{path} is missing: run run_sweep first")
        return None
    frame = read_parquet(path)
    if seeds is not None:
        missing = sorted(set(seeds) - set(frame["seed"].unique()))
        if missing and kind != "embeddings":
            raise ValueError(f"{path} has no rows for seeds {missing}")
        frame = frame[frame["seed"].isin(seeds)].reset_index(drop=True)
    return frame
