"""The experiment engine: schedule a sweep's chunks on a pool, train and measure them, merge.

``run_sweep([TrainConfig(...), ...], seeds)`` trains every (config, seed) that has no valid
result yet, on a local process pool by default or on any ``concurrent.futures.Executor`` (a dask
cluster's ``Client.get_executor()`` included), then runs the APC pass (`replication.experiment.measure`)
under a `CoverageConfig` and merges everything into the store (`replication.experiment.store`). A rerun
reuses complete chunks made by the same code, so an interrupted sweep redoes only unfinished
ones; a changed config gets a new hash and never overwrites. What is missing is planned by
`replication.experiment.planning`, a chunk is trained by `replication.experiment.training`, the
bars are `replication.experiment.progress`'s. One schedule serves every executor
(`_Sweep`; ``workers=1`` runs it in this process): the APC pass of a chunk starts as soon as it
is trained; with a pooled reference map, which needs every pooled method's states, training
comes first, then the APC pass.

**Same seed, same numbers.** A seed's results do not depend on the seeds it trains beside: every
seed has its own streams, and every batched operation of the learner computes each seed's rows
as it would alone (tested bitwise over 300 episodes). So ``workers``, ``chunk_size``, the
executor and the other methods of a sweep change only the speed, never a stored byte.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing.context import SpawnContext, SpawnProcess
from pathlib import Path
from typing import Any, Iterable

from replication.experiment import cluster
from replication.experiment.config import CoverageConfig, TrainConfig
from replication.experiment.paths import store_root
from replication.experiment.planning import (merge_coverage, merge_training, plan_measuring,
                                             plan_training, reference_fits, split,
                                             trained_where, unmeasured, write_coverage_config)
from replication.experiment.progress import Bars
from replication.experiment.store import RunStore
from replication.experiment.training import Part, job_id, train_chunk

__all__ = ["run_sweep", "run_config", "Interrupted"]


def _train_job(parts: list[Part], root: str, progress: bool) -> list[Part]:
    """Train the parts as one lockstep chunk (a pool's task)."""
    train_chunk(parts, root, progress=progress)
    return parts


def _measure_job(parts: list[Part], root: str, coverage: CoverageConfig,
                 pool_seeds: list[int]) -> list[Part]:
    """Measure the parts' stored runs under `coverage` (a pool's task)."""
    from replication.experiment.measure import measure_chunk

    job = job_id(parts)
    for config, seeds in parts:
        measure_chunk(root, config, coverage, seeds, pool_seeds, job=job)
    return parts


# ----------------------------------------------------------------------------- sweeps


class _InProcess(Executor):
    """An executor that runs each call at once, in this process (``workers=1``): the sweep is
    scheduled the same way as on a pool, and training shows its per-episode progress bar. A
    failing call raises at once, so nothing after it runs (as a sequential loop would)."""

    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> Future:
        future: Future = Future()
        future.set_result(fn(*args, **kwargs))
        return future


def run_sweep(
    configs: Iterable[TrainConfig],
    seeds: Iterable[int],
    *,
    coverage: CoverageConfig | None = CoverageConfig(),
    root: str | Path | None = None,
    executor: Executor | None = None,
    workers: int | None = None,
    chunk_size: int | None = None,
    progress: bool = True,
    reuse_stale: bool = False,
) -> dict[str, Path]:
    """Train and measure every config for `seeds`, reusing whatever is already stored.

    The plan: what is missing (the (config, seed) runs not yet trained, and those not yet
    measured under `coverage`), train it, measure it, merge. Runs still to train are split into
    chunks that train in lockstep, configs that differ only in their start method side by side;
    by default the runs of each lockstep group are split evenly over `workers` processes
    (default: the machine's cores), or `chunk_size` runs per chunk. Chunks run on `executor`
    (any ``concurrent.futures.Executor``), else on the process's dask cluster
    (`replication.experiment.cluster.use_scheduler`), else on a local process pool; ``workers=1``
    without either runs in this process with a per-episode progress bar. ``coverage=None`` skips APC. Ctrl-C on a local pool
    stops within seconds (`Interrupted`); every chunk finished is stored.
    Results made by other code are recomputed unless ``reuse_stale=True``. `root` defaults to
    ``data/runs``. Returns ``{config hash: run dir}``.

    Example:

        >>> import tempfile
        >>> from replication.dqn import DQNConfig
        >>> from replication.experiment.config import TrainConfig
        >>> from replication.experiment.engine import run_sweep
        >>> dqn = DQNConfig(learning_starts=20)
        >>> configs = [TrainConfig(method=m, episodes=6, k=3, states_per_batch=50, eval_every=0, dqn=dqn) for m in ("baseline", "coverage")]
        >>> dirs = run_sweep(configs, [0, 1], coverage=None, root=tempfile.mkdtemp(), workers=1, progress=False)
        >>> sorted(p.parent.name for p in dirs.values())  # one run folder per config, every seed in it
        ['baseline', 'coverage']
    """
    configs = list(configs)
    seeds = sorted(set(int(s) for s in seeds))
    if not configs or not seeds:
        raise ValueError("run_sweep needs at least one config and one seed")
    if len({c.hash for c in configs}) != len(configs):
        raise ValueError("run_sweep got the same config twice")
    root = str(root if root is not None else store_root())
    if executor is None:  # the process's dask cluster, where `cluster.use_scheduler` set one
        executor, threads = cluster.default()
        workers = workers or threads
    workers = workers or os.cpu_count() or 1
    jobs = []
    for pairs in plan_training(configs, seeds, root, reuse_stale).values():
        jobs += split(pairs, chunk_size or max(1, math.ceil(len(pairs) / workers)))
    in_process = executor is None and workers == 1
    pool = executor or (_InProcess() if in_process else ProcessPoolExecutor(
        max_workers=workers, mp_context=WORKERS, initializer=_ignore_interrupt))
    sweep = _Sweep(configs, seeds, coverage, root, reuse_stale, workers, chunk_size)
    to_train = sum(len(s) for parts in jobs for _, s in parts)
    try:
        reused = len(configs) * len(seeds) - to_train
        sweep.run(pool, jobs, Bars(progress, to_train, per_episode=in_process, reused=reused,
                                   where=trained_where(configs, root) if reused and not to_train
                                   else ""))
    except KeyboardInterrupt:
        if executor is None and not in_process:
            raise Interrupted(_stop_in_flight(pool, sweep.training)) from None
        raise
    finally:
        if executor is None:
            pool.shutdown()
    return {config.hash: RunStore.of(root, config).dir for config in configs}


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep on a local pool: the sweep stopped within seconds, its workers
    terminated; `stopped`: the chunks that were in flight (their runs are not stored: a rerun
    trains them). Every chunk finished before is stored, and a rerun reuses it.

    Example:

        >>> from replication.experiment.engine import Interrupted
        >>> stopped = Interrupted(2)  # what run_sweep raises on Ctrl-C on a local pool
        >>> isinstance(stopped, KeyboardInterrupt), stopped.stopped
        (True, 2)
    """

    def __init__(self, stopped: int) -> None:
        super().__init__(stopped)
        self.stopped = stopped


def _ignore_interrupt() -> None:
    """A pool worker's initializer: Ctrl-C reaches the sweep's own process only, which stops
    its workers itself (`_stop_in_flight`). The worker starts with Ctrl-C blocked
    (`_WorkerProcess`); here it is ignored, then unblocked, so one held meanwhile is discarded."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


class _WorkerProcess(SpawnProcess):
    """A spawned pool worker that no Ctrl-C interrupts while it still imports, before its
    initializer runs, so none prints a worker's traceback: it is started with Ctrl-C blocked, a
    mask it keeps across exec. In this process a Ctrl-C meanwhile is held and delivered right
    after the start."""

    def start(self) -> None:
        import signal

        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            super().start()
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


class _Workers(SpawnContext):
    """The spawn start method with `_WorkerProcess` workers."""

    Process = _WorkerProcess


WORKERS = _Workers()
"""The local pool's multiprocessing context (`run_sweep`)."""


def _stop_in_flight(pool: ProcessPoolExecutor, training: dict) -> int:
    """After a Ctrl-C: ignore any further one, cancel the chunks not started, terminate the
    workers now; how many training chunks were running."""
    import multiprocessing
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not tear the cleanup
    # the pool marks running the chunks it has handed to its call queue too: at most one per
    # worker executes
    running = min(sum(1 for future in training if future.running()), pool._max_workers)
    for child in multiprocessing.active_children():
        child.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    return running


@dataclass
class _Sweep:
    """One `run_sweep` call's schedule: training and APC on one pool with no core left idle
    between them. The reference maps, which need no trained run, are fitted beside the
    training, and each training chunk's runs are measured as soon as it is written (their
    states are read from the chunk) while this process merges what is done. A pooled map needs
    every member trained, so under one measuring starts after training is merged. The jobs are
    the same whatever the order, so the bytes are too (`tests/test_engine.py`)."""

    configs: list[TrainConfig]
    seeds: list[int]
    coverage: CoverageConfig | None
    root: str
    reuse_stale: bool
    workers: int
    chunk_size: int | None
    training: dict = field(default_factory=dict)
    """The training chunks submitted and not yet done: future -> its parts."""

    @property
    def _pooled(self) -> bool:
        return self.coverage is not None and self.coverage.reference == "pooled"

    def _unmeasured(self, config: TrainConfig, seeds: list[int]) -> list[tuple[TrainConfig, int]]:
        return unmeasured(config, seeds, self.coverage, self.root, self.reuse_stale, self.seeds)

    def _start(self, pool: Executor, jobs: list[list[Part]], bars: Bars) -> tuple:
        """Submit the training chunks (and the reference fits they do not hold up): the
        training futures, the fit futures, and the runs that can be measured at once."""
        from replication.experiment.measure import ensure_reference_map

        fits, ready = [], []
        if self.coverage is not None and not self._pooled:
            for config in self.configs:
                write_coverage_config(config, self.seeds, self.coverage, self.root)
            fits = [pool.submit(ensure_reference_map, self.root, c, self.coverage)
                    for c in reference_fits(self.configs, self.coverage, self.root)]
        training = {pool.submit(_train_job, parts, self.root, bars.per_episode): parts
                    for parts in jobs}
        if self.coverage is not None and not self._pooled:
            being_trained = {(id(c), s) for parts in jobs for c, part in parts for s in part}
            ready = [pair for config in self.configs for pair in self._unmeasured(
                config, [s for s in self.seeds if (id(config), s) not in being_trained])]
        return training, fits, ready

    def _measure(self, pool: Executor, ready: list, bars: Bars) -> set:
        # four measuring jobs per worker and wave: the last one to finish leaves the other
        # cores idle for less than with one job per worker
        size = self.chunk_size or max(1, math.ceil(len(ready) / (4 * self.workers)))
        return {bars.measuring(pool.submit(_measure_job, parts, self.root, self.coverage,
                                           self.seeds), parts) for parts in split(ready, size)}

    def run(self, pool: Executor, jobs: list[list[Part]], bars: Bars) -> None:
        """Train what is missing, measure it, merge: the whole plan on `pool`."""
        try:
            training, fits, ready = self._start(pool, jobs, bars)
            self.training = training
            bars.fitting(fits)
            running, merged = set(fits) | set(training), False
            while True:
                if not training and not merged:  # training is over: merge while workers measure
                    merge_training(self.configs, self.root, self.reuse_stale)
                    merged = True
                    if self._pooled:  # fits the pooled map here, now that its members exist
                        ready = plan_measuring(self.configs, self.seeds, self.coverage,
                                                self.root, self.reuse_stale)
                if ready and all(f.done() for f in fits):
                    running |= self._measure(pool, ready, bars)
                    ready = []
                if not running:
                    break
                done, running = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    future.result()
                    for config, part in training.pop(future, []):
                        bars.trained(len(part))
                        if self.coverage is not None and not self._pooled:
                            ready += self._unmeasured(config, part)
                    bars.measured(future)
                    bars.fitted(future)
        finally:
            bars.close()
        if self.coverage is not None:
            merge_coverage(self.configs, self.seeds, self.coverage, self.root, self.reuse_stale)


def run_config(config: TrainConfig, seeds: list[int], **kwargs: Any) -> Path:
    """`run_sweep` of one config; returns its run directory.

    Example:

        >>> import tempfile
        >>> from replication.dqn import DQNConfig
        >>> from replication.experiment.config import TrainConfig
        >>> from replication.experiment.engine import run_config
        >>> config = TrainConfig(episodes=6, k=3, states_per_batch=50, eval_every=0, dqn=DQNConfig(learning_starts=20))
        >>> folder = run_config(config, [0], coverage=None, root=tempfile.mkdtemp(), workers=1, progress=False)
        >>> folder.name == config.hash
        True
    """
    return run_sweep([config], seeds, **kwargs)[config.hash]
