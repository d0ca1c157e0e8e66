"""The experiment engine: train seeds in chunks, store them, measure APC, resume what is missing.

``run_sweep([TrainConfig(...), ...], seeds)`` trains every (config, seed) that has no valid
result yet, on a local process pool by default or on any ``concurrent.futures.Executor`` (a dask
cluster's ``Client.get_executor()`` included), then runs the APC pass (`replication.experiment.measure`)
under a `CoverageConfig` and merges everything into the store (`replication.experiment.store`). A rerun
reuses complete chunks made by the same code, so an interrupted sweep redoes only unfinished
ones; a changed config gets a new hash and never overwrites. One schedule serves every executor
(`_Sweep`; ``workers=1`` runs it in this process): the APC pass of a chunk starts as soon as it
is trained; with a pooled reference map, which needs every pooled method's states, training
comes first, then the APC pass.

**Same seed, same numbers.** A seed's results do not depend on the seeds it trains beside: every
seed has its own streams, and every batched operation of the learner computes each seed's rows
as it would alone (tested bitwise over 300 episodes). So ``workers``, ``chunk_size``, the
executor and the other methods of a sweep change only the speed, never a stored byte.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Iterable


from replication.experiment.config import CoverageConfig, TrainConfig, as_dict, lockstep_key
from replication.envs.greedy import evaluate_snapshots, greedy_frame
from replication.experiment import cluster
from replication.envs.registry import env_spec
from replication.methods import make_selectors
from replication.experiment.paths import store_root
from replication.experiment.provenance import (code_fingerprint, config_hash, git_commit, package_versions,
                                    write_json)
from replication.experiment.results import RunTables, load
from replication.experiment.store import RunStore, episodes_frame, states_frame

__all__ = ["run_sweep", "run_config", "Interrupted", "train_learner", "flushed_denormals", "train_chunk", "load", "RunTables",
           "lockstep_key"]  # re-exported: lockstep_key (experiment.config), load and RunTables
# (experiment.results), where notebooks and users have always found them

Part = tuple[TrainConfig, list[int]]
"""A config and some of its seeds."""



def _task(config: TrainConfig, seeds: list[int]):
    return env_spec(config.env).task(seeds, config.env_id)


# ----------------------------------------------------------------------------- training


def _bar(progress: bool, total: int | None, unit: str, desc: str, position: int = 0) -> Any:
    """A tqdm bar (a widget in JupyterLab, text elsewhere), or None without `progress`."""
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, unit=unit, desc=desc, position=position)


def _flushing() -> bool:
    """Whether the CPU flushes denormal floats now (then a float32 denormal reads as 0)."""
    import numpy as np

    return bool(np.float32(1e-39) * np.float32(1.0) == 0)


@contextlib.contextmanager
def flushed_denormals():
    """Denormal floats flushed to zero for the block, the previous mode restored after.

    Why: denormals (Adam's first moment of a dead unit decays through them) make each kernel
    touching them several times slower; flushed, training is faster with every stored byte
    unchanged (their contributions lie below float32's resolution of the weights; tested in
    tests/test_determinism.py; the speed-up measured in the commit that added it). Scoped,
    because the mode is process-wide CPU state other code (t-SNE, hypothesis) must not inherit.
    """
    import torch

    before = _flushing()
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(before)


def train_learner(task: Any, seeds: list[int], episodes: int, dqn: Any, *, k: int,
              states_per_batch: int, k_steps: int = 0, record_steps: bool = False,
              selectors: list | None = None,
              max_steps: int | None = None, eval_every: int = 0, eval_every_steps: int = 0,
              progress: Any = None, learner: str = "dqn") -> tuple[Any, list[dict], list[dict]]:
    """The registered `learner` (`replication.experiment.lockstep.register_learner`; ``dqn``:
    `StackedDQN` with `dqn`) trained on `task` by `run_lockstep` for `episodes` episodes or `max_steps`
    env steps, every episode's start from `selectors` (one per seed; None entries or None: the
    env's own starts), visited states recorded every `k` episodes (or `k_steps` env steps; with
    `record_steps` each with its step in its episode), the
    networks snapshotted every `eval_every` episodes or `eval_every_steps` env steps (both 0:
    never). Returns the `LockstepResult`, the recorded batches and the snapshots."""
    from replication.experiment.lockstep import (SelectorStarts, Snapshots, StateRecorder,
                                                 learner_spec, run_lockstep)

    spec = learner_spec(learner)
    agent = spec.make(seeds, task.obs_dim, task.n_actions, dqn)
    recorder = StateRecorder(seeds, k, episodes, states_per_batch, spec.q_values, k_steps=k_steps,
                             record_steps=record_steps)
    starts = SelectorStarts(selectors or [None] * len(seeds),
                            abstraction=getattr(task, "abstraction", None))
    hooks: tuple = (recorder, starts) if starts.observes else (recorder,)
    snapshots = (Snapshots(seeds, eval_every, episodes, every_steps=eval_every_steps)
                 if eval_every or eval_every_steps else None)
    if snapshots is not None:
        hooks += (snapshots,)
    with flushed_denormals():
        result = run_lockstep(task, agent, seeds, episodes, max_steps=max_steps, starts=starts,
                              hooks=hooks, progress=progress)
    return result, recorder.batches, snapshots.taken if snapshots else []


def _train(parts: list[Part], progress: bool):
    """One lockstep run of every part's seeds: (task, LockstepResult, batches, greedy rows)."""
    base = parts[0][0]
    seeds = [s for _, part_seeds in parts for s in part_seeds]
    task = _task(base, seeds)
    selectors: list = []
    for config, part_seeds in parts:
        selectors += make_selectors(config, task.adapter, part_seeds) or [None] * len(part_seeds)
    total = len(seeds) * base.episodes if base.env_steps is None else None
    bar = _bar(progress, total, "episode", ", ".join(f"{c.method} {min(p)}-{max(p)}"
                                                      for c, p in parts))
    result, batches, taken = train_learner(
        task, seeds, base.episodes, base.dqn, k=base.k, states_per_batch=base.states_per_batch,
        k_steps=base.k_steps, record_steps=base.record_steps,
        selectors=selectors, max_steps=base.env_steps, eval_every=base.eval_every,
        eval_every_steps=base.eval_every_steps, learner=base.learner,
        progress=bar.update if bar is not None else None)
    if bar is not None:
        bar.close()
    spec = env_spec(base.env)
    greedy = (evaluate_snapshots(spec.greedy, taken, base.eval_episodes,
                                 env_id=base.env_id if spec.env_ids else None) if taken else [])
    return task, result, batches, greedy


def train_chunk(parts: list[Part], root: str | Path, progress: bool = False) -> list[Part]:
    """Train every (config, seeds) part in one lockstep run and write each part's chunk files.

    All parts must share a `lockstep_key` (env, episodes, k, states per batch, DQN); their methods
    may differ. Seeds are independent, so a seed's results do not depend on its company.
    """
    import torch

    if len({lockstep_key(config) for config, _ in parts}) != 1:
        raise ValueError("parts of one chunk must differ only in their start method")
    # One torch thread: a core per chunk (parallelism comes from the pool), and the kernels
    # whose batch invariance is tested. Left at 1 (restoring it would race between chunks
    # that run as threads of one process, e.g. on a threaded dask cluster).
    torch.set_num_threads(1)
    start = time.perf_counter()
    task, result, batches, greedy = _train(parts, progress)
    timing = {"seconds": time.perf_counter() - start, "job": _job_id(parts)}
    code, offset = code_fingerprint("training"), 0
    for config, part_seeds in parts:
        indices = set(range(offset, offset + len(part_seeds)))
        offset += len(part_seeds)
        rows = [r for r in result.episodes if r["index"] in indices]
        chunk_batches = [b for b in batches if b["index"] in indices]
        chunk_greedy = greedy_frame([g for g in greedy if g["index"] in indices])
        networks: dict[str, Any] = {"seeds": torch.tensor(part_seeds)}
        for j in range(len(result.final_params[0])):
            networks[f"p{j}"] = torch.cat([result.final_params[i][j] for i in sorted(indices)])
        RunStore.of(root, config).write_chunk(
            part_seeds, code, episodes_frame(rows, list(task.adapter.names)),
            states_frame(chunk_batches), networks, chunk_greedy, timing=timing)
    return parts


def _job_id(parts: list[Part]) -> str:
    """The id of one pool task, the same in the manifest of each part it wrote: the parts' config
    hashes and seeds (`benchmarks/scaling.py` groups a task's parts by it)."""
    return config_hash([[config.hash, sorted(int(s) for s in seeds)] for config, seeds in parts])


def _train_job(parts: list[Part], root: str, progress: bool) -> list[Part]:
    """Train the parts as one lockstep chunk (a pool's task)."""
    train_chunk(parts, root, progress=progress)
    return parts


def _measure_job(parts: list[Part], root: str, coverage: CoverageConfig,
                 pool_seeds: list[int]) -> list[Part]:
    """Measure the parts' stored runs under `coverage` (a pool's task)."""
    from replication.experiment.measure import measure_chunk

    job = _job_id(parts)
    for config, seeds in parts:
        measure_chunk(root, config, coverage, seeds, pool_seeds, job=job)
    return parts


# ----------------------------------------------------------------------------- sweeps


def _parts(pairs: Iterable[tuple[TrainConfig, int]]) -> list[Part]:
    """(config, seed) pairs as parts per config, configs in their first-appearance order."""
    parts: dict[int, Part] = {}
    for config, seed in pairs:
        parts.setdefault(id(config), (config, []))[1].append(seed)
    return list(parts.values())


def _split(pairs: list[tuple[TrainConfig, int]], size: int) -> list[list[Part]]:
    """Pieces of at most `size` (config, seed) pairs, as parts per config, each config's seeds
    spread evenly over the pieces: the pairs are ordered by their position within their config
    (the seed's rank over the config's count) before they are cut, so that with 2 workers each
    chunk holds half of every method's seeds. Methods differ in cost per run (DESSCA's buffer,
    coverage's episode lengths), and consecutive pieces gave one worker the costly methods."""
    keyed = sorted((((2 * rank + 1) / (2 * len(seeds)), order, config, seed)
                    for order, (config, seeds) in enumerate(_parts(pairs))
                    for rank, seed in enumerate(seeds)), key=lambda item: item[:2])
    return [_parts((config, seed) for _, _, config, seed in
                   sorted(keyed[start:start + size], key=lambda item: item[1]))
            for start in range(0, len(keyed), size)]


def _plan_training(configs: list[TrainConfig], seeds: list[int], root: str,
                   reuse_stale: bool) -> dict[str, list]:
    """The (config, seed) pairs still to train, per lockstep group."""
    to_train: dict[str, list[tuple[TrainConfig, int]]] = {}
    for config in configs:
        store = RunStore.of(root, config)
        store.write_config({"train": as_dict(config), "hash": config.hash,
                            "code": code_fingerprint("training"), "git_commit": git_commit(),
                            "versions": package_versions()})
        trained = store.finished_seeds(code_fingerprint("training"), reuse_stale)
        to_train.setdefault(lockstep_key(config), []).extend(
            (config, s) for s in seeds if s not in trained)
    return to_train


def _write_coverage_config(config: TrainConfig, seeds: list[int], coverage: CoverageConfig,
                           root: str) -> None:
    from replication.experiment.measure import coverage_id

    store, cid = RunStore.of(root, config), coverage_id(root, config, coverage, seeds)
    write_json(store.coverage_dir(cid) / "config.json",
               {"coverage": as_dict(coverage), "hash": coverage.hash, "id": cid,
                "code": code_fingerprint("coverage")})


def _unmeasured(config: TrainConfig, seeds: list[int], coverage: CoverageConfig, root: str,
                reuse_stale: bool, pool_seeds: list[int]) -> list[tuple[TrainConfig, int]]:
    """The (config, seed) pairs of trained `seeds` that have no valid APC under `coverage`
    (`pool_seeds`: the sweep's seeds, which a pooled reference pools)."""
    from replication.experiment.measure import coverage_id

    store = RunStore.of(root, config)
    measured = store.finished_coverage(coverage_id(root, config, coverage, pool_seeds),
                                       code_fingerprint("coverage"), store.seed_digests(),
                                       reuse_stale)
    return [(config, s) for s in seeds if s not in measured]


def _plan_measuring(configs: list[TrainConfig], seeds: list[int], coverage: CoverageConfig,
                    root: str, reuse_stale: bool) -> list[tuple[TrainConfig, int]]:
    """The (config, seed) pairs still to measure under `coverage` (every env's reference map is
    fitted here, once, before the workers need it)."""
    from replication.experiment.measure import ensure_reference_map

    to_measure = []
    for config in configs:
        if "reference" in coverage.modes:
            ensure_reference_map(root, config, coverage, seeds)
        _write_coverage_config(config, seeds, coverage, root)
        to_measure += _unmeasured(config, seeds, coverage, root, reuse_stale, seeds)
    return to_measure


def _reference_fits(configs: list[TrainConfig], coverage: CoverageConfig,
                    root: str) -> list[TrainConfig]:
    """One config per distinct reference map that `coverage` needs and the cache lacks (none for
    per-batch APC alone)."""
    from replication.experiment.measure import reference_identity
    from replication.experiment.store import ReferenceCache

    if "reference" not in coverage.modes:
        return []
    fits: dict[str, TrainConfig] = {}
    for config in configs:
        key = config_hash(reference_identity(root, config, coverage))
        if key not in fits and ReferenceCache(root, config.env, key).load() is None:
            fits[key] = config
    return list(fits.values())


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
    without either runs in this process with a per-episode progress bar. ``coverage=None`` skips APC.
    Results made by other code are recomputed unless ``reuse_stale=True``. `root` defaults to
    ``data/runs``. Returns ``{config hash: run dir}``.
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
    for pairs in _plan_training(configs, seeds, root, reuse_stale).values():
        jobs += _split(pairs, chunk_size or max(1, math.ceil(len(pairs) / workers)))
    in_process = executor is None and workers == 1
    pool = executor or (_InProcess() if in_process else ProcessPoolExecutor(
        max_workers=workers, mp_context=get_context("spawn"), initializer=_ignore_interrupt))
    sweep = _Sweep(configs, seeds, coverage, root, reuse_stale, workers, chunk_size)
    to_train = sum(len(s) for parts in jobs for _, s in parts)
    try:
        sweep.run(pool, jobs, _Bars(progress, to_train, per_episode=in_process,
                                    reused=len(configs) * len(seeds) - to_train))
    except KeyboardInterrupt:
        if executor is None and not in_process:
            raise Interrupted(_finish_in_flight(pool)) from None
        raise
    finally:
        if executor is None:
            pool.shutdown()
    return {config.hash: RunStore.of(root, config).dir for config in configs}


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep on a local pool; `kept_in_flight`: whether the chunks running then
    were let finish (and are stored: a rerun reuses them) or abandoned by a second Ctrl-C."""

    def __init__(self, kept_in_flight: bool) -> None:
        super().__init__(kept_in_flight)
        self.kept_in_flight = kept_in_flight


def _ignore_interrupt() -> None:
    """A pool worker's initializer: Ctrl-C reaches the sweep's own process only, which decides
    what its workers finish (`_finish_in_flight`)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _finish_in_flight(pool: ProcessPoolExecutor) -> bool:
    """After a Ctrl-C: cancel the chunks not started, let the running ones finish and write
    their results (True); a second Ctrl-C terminates the workers instead (False)."""
    import multiprocessing
    import sys

    print("interrupted: the chunks in flight finish and are kept; Ctrl-C again to abandon them",
          file=sys.stderr, flush=True)
    try:
        pool.shutdown(wait=True, cancel_futures=True)
        return True
    except KeyboardInterrupt:
        for child in multiprocessing.active_children():
            child.terminate()
        return False


def _merge_training(configs: list[TrainConfig], root: str, reuse_stale: bool) -> None:
    for config in configs:
        RunStore.of(root, config).merge(code_fingerprint("training"), reuse_stale)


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

    @property
    def _pooled(self) -> bool:
        return self.coverage is not None and self.coverage.reference == "pooled"

    def _unmeasured(self, config: TrainConfig, seeds: list[int]) -> list[tuple[TrainConfig, int]]:
        return _unmeasured(config, seeds, self.coverage, self.root, self.reuse_stale, self.seeds)

    def _start(self, pool: Executor, jobs: list[list[Part]], bars: "_Bars") -> tuple:
        """Submit the training chunks (and the reference fits they do not hold up): the
        training futures, the fit futures, and the runs that can be measured at once."""
        from replication.experiment.measure import ensure_reference_map

        fits, ready = [], []
        if self.coverage is not None and not self._pooled:
            for config in self.configs:
                _write_coverage_config(config, self.seeds, self.coverage, self.root)
            fits = [pool.submit(ensure_reference_map, self.root, c, self.coverage)
                    for c in _reference_fits(self.configs, self.coverage, self.root)]
        training = {pool.submit(_train_job, parts, self.root, bars.per_episode): parts
                    for parts in jobs}
        if self.coverage is not None and not self._pooled:
            being_trained = {(id(c), s) for parts in jobs for c, part in parts for s in part}
            ready = [pair for config in self.configs for pair in self._unmeasured(
                config, [s for s in self.seeds if (id(config), s) not in being_trained])]
        return training, fits, ready

    def _measure(self, pool: Executor, ready: list, bars: "_Bars") -> set:
        # four measuring jobs per worker and wave: the last one to finish leaves the other
        # cores idle for less than with one job per worker
        size = self.chunk_size or max(1, math.ceil(len(ready) / (4 * self.workers)))
        return {bars.measuring(pool.submit(_measure_job, parts, self.root, self.coverage,
                                           self.seeds), parts) for parts in _split(ready, size)}

    def run(self, pool: Executor, jobs: list[list[Part]], bars: "_Bars") -> None:
        """Train what is missing, measure it, merge: the whole plan on `pool`."""
        try:
            training, fits, ready = self._start(pool, jobs, bars)
            bars.fitting(fits)
            running, merged = set(fits) | set(training), False
            while True:
                if not training and not merged:  # training is over: merge while workers measure
                    _merge_training(self.configs, self.root, self.reuse_stale)
                    merged = True
                    if self._pooled:  # fits the pooled map here, now that its members exist
                        ready = _plan_measuring(self.configs, self.seeds, self.coverage,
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
            _merge_coverage(self.configs, self.seeds, self.coverage, self.root, self.reuse_stale)


class _Bars:
    """A sweep's progress: a bar of trained runs (saying how many the store already held), one
    of the reference maps being fitted, and one of measured runs (in this process,
    ``per_episode``, training draws its own per-episode bar instead). A sweep with nothing to
    train says so in one line instead of a bar at 0."""

    def __init__(self, progress: bool, to_train: int, per_episode: bool = False,
                 reused: int = 0) -> None:
        self._measure: dict = {}
        self._fits: set = set()
        self.progress, self.per_episode = progress, progress and per_episode
        label = f"train ({reused} runs reused)" if reused else "train"
        self.train = (None if per_episode or not to_train
                      else _bar(progress, to_train, "run", label))
        if progress and not to_train and reused:
            _say(f"train: all {reused} runs reused from the store")
        self.maps = None
        self.measure = _bar(progress, 0, "run", "measure", position=1)

    def fitting(self, fits: list) -> None:
        """The reference maps being fitted (each once per store, then cached)."""
        self._fits = set(fits)
        if fits:
            self.maps = _bar(self.progress, len(fits), "map",
                             "fitting the reference map (once per store)", position=2)

    def fitted(self, future: Any) -> None:
        if future in self._fits:
            self._fits.discard(future)
            if self.maps is not None:
                self.maps.update(1)

    def trained(self, n: int) -> None:
        if self.train is not None:
            self.train.update(n)

    def measuring(self, future: Any, parts: list[Part]) -> Any:
        self._measure[future] = sum(len(s) for _, s in parts)
        if self.measure is not None:
            self.measure.total += self._measure[future]
            self.measure.refresh()
        return future

    def measured(self, future: Any) -> None:
        n = self._measure.pop(future, 0)
        if n and self.measure is not None:
            self.measure.update(n)

    def close(self) -> None:
        for bar in (self.train, self.maps, self.measure):
            if bar is not None:
                bar.close()


def _say(line: str) -> None:
    """One line beside the progress bars (tqdm's, so a bar is not torn)."""
    from tqdm.auto import tqdm

    tqdm.write(line)


def _merge_coverage(configs: list[TrainConfig], seeds: list[int], coverage: CoverageConfig,
                    root: str, reuse_stale: bool) -> None:
    from replication.experiment.measure import coverage_id

    for config in configs:
        RunStore.of(root, config).merge_coverage(coverage_id(root, config, coverage, seeds),
                                                 code_fingerprint("coverage"), reuse_stale)


def run_config(config: TrainConfig, seeds: list[int], **kwargs: Any) -> Path:
    """`run_sweep` of one config; returns its run directory."""
    return run_sweep([config], seeds, **kwargs)[config.hash]
