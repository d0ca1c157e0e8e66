"""The APC pass: from a run's stored states to APC per batch, in each embedding mode.

`reference_map` fits (once, cached in the store) the env's reference t-SNE map; `measure_chunk`
computes APC of every stored batch of some seeds under a `CoverageConfig` and writes it as a
coverage chunk of the run (`replication.experiment.store`), with the 2-D embeddings of the seeds the figures
show.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from replication.experiment.config import CoverageConfig, TrainConfig, as_dict, without_starts
from replication.coverage import CoverageTracker, OccupancyGrid, ReferenceMap
from replication.experiment.provenance import code_fingerprint, config_hash, git_commit, package_versions
from replication.seeding import rng
from replication.experiment.store import ReferenceCache, RunStore, state_columns

__all__ = ["reference_map", "ensure_reference_map", "reference_identity", "coverage_id", "measure_chunk",
           "fit_size_sensitivity", "setting_sensitivity", "final_apc", "EMBEDDING_COLUMNS"]

EMBEDDING_COLUMNS = ["seed", "episode", "mode", "x", "y", "q_first_action"]


def final_apc(coverage: pd.DataFrame, mode: str, cell_size: float | None = None) -> pd.Series:
    """Per seed, the APC in `mode` after its last batch (seed -> APC), at `cell_size` (None: the
    only cell size measured; a ValueError where the pass counted several)."""
    rows = coverage[coverage["mode"] == mode]
    sizes = sorted(rows["cell_size"].unique())
    if cell_size is None and len(sizes) > 1:
        raise ValueError(f"this {mode} pass counted cell sizes {sizes}: give cell_size")
    if cell_size is not None:
        rows = rows[rows["cell_size"] == cell_size]
        if rows.empty:
            raise ValueError(f"cell_size={cell_size} was not counted; counted: {sizes}")
    return rows.sort_values(["seed", "episode"], kind="stable").groupby("seed")["apc"].last()


def member_store(root: str | Path, train: TrainConfig, method: str) -> RunStore:
    """The stored run of `method` that trains beside `train`: `train` itself for its own method,
    otherwise the one stored run of `method` whose config differs from `train`'s only in how
    starts are chosen (`without_starts`; each method has parameters of its own)."""
    if method == train.method:
        return RunStore.of(root, train)
    shared = without_starts(as_dict(train))
    found = []
    for path in sorted((Path(root) / train.env / method).glob("*/config.json")):
        if without_starts(json.loads(path.read_text())["train"]) == shared:
            found.append(path.parent.name)
    if len(found) > 1:
        raise ValueError(f"pooled reference: {len(found)} stored {method} runs ({found}) train "
                         f"beside {train.method}; pool from a store that holds one of them")
    if not found:
        raise FileNotFoundError(f"pooled reference: no stored {method} run trains beside "
                                f"{train.method} ({train.hash}); train it first")
    return RunStore(root, train.env, method, found[0])


def _pool_members(root: str | Path, train: TrainConfig, coverage: CoverageConfig,
                  seeds: list[int]) -> list[dict]:
    """A pooled map's members: per method its config hash and the digest of its seeds' states."""
    members = []
    for method in coverage.pooled_methods:
        store = member_store(root, train, method)
        digests = store.seed_digests()
        missing = sorted(set(seeds) - set(digests))
        if missing:
            raise FileNotFoundError(f"pooled reference: {method} has no stored states for seeds "
                                    f"{missing}; train it first")
        members.append({"method": method, "train": store.dir.name,
                        "states": config_hash([digests[s] for s in sorted(seeds)])})
    return members


def reference_identity(root: str | Path, train: TrainConfig, coverage: CoverageConfig,
                       seeds: list[int] | None = None) -> dict:
    """What identifies the reference map of `coverage` for `train`'s env: the sample, the code,
    and for ``pooled`` the member runs (methods, config hashes, states digests) and seeds."""
    key = {**coverage.reference_key(train), "code": code_fingerprint("coverage")}
    if coverage.reference == "pooled":
        if not seeds:
            raise ValueError("a pooled reference needs the seeds whose states it pools")
        key["members"] = _pool_members(root, train, coverage, seeds)
        key["seeds"] = sorted(int(s) for s in seeds)
    return key


def coverage_id(root: str | Path, train: TrainConfig, coverage: CoverageConfig,
                seeds: list[int] | None = None) -> str:
    """The folder name of a run's APC under `coverage`: the coverage hash, with the pool's
    identity for a pooled reference (so another pool is measured anew, never reused)."""
    if coverage.reference != "pooled":
        return coverage.hash
    return config_hash({"coverage": coverage.hash,
                        "pool": reference_identity(root, train, coverage, seeds)})


def _reference_states(root: str | Path, train: TrainConfig, coverage: CoverageConfig,
                      seeds: list[int] | None) -> np.ndarray:
    if coverage.reference == "pooled":
        share = coverage.reference_states // len(coverage.pooled_methods)
        parts = []
        for j, method in enumerate(coverage.pooled_methods):
            frame, _ = member_store(root, train, method).states(seeds)
            states = frame.sort_values(["seed", "episode"], kind="stable")[state_columns(frame)]
            pick = rng(coverage.reference_seed, "reference/pool", j).choice(
                len(states), size=min(share, len(states)), replace=False)
            parts.append(states.to_numpy(np.float64)[np.sort(pick)])
        return np.concatenate(parts)
    from replication.envs.registry import env_spec
    from replication.envs.rollouts import random_rollout_states

    env, adapter = env_spec(train.env).make(train.env_id)
    box = adapter if coverage.reference == "box" else None
    states = random_rollout_states(env, box, coverage.reference_states, coverage.reference_seed)
    env.close()
    return states


def _fit_reference(root: str | Path, train: TrainConfig, coverage: CoverageConfig,
                   seeds: list[int] | None, key: dict, cache: ReferenceCache) -> ReferenceMap:
    import time

    start = time.perf_counter()
    states = _reference_states(root, train, coverage, seeds)
    fitted = ReferenceMap.fit(states, seed=coverage.reference_seed)
    cache.save(fitted.to_arrays(), {"key": key, "git_commit": git_commit(),
                                    "versions": package_versions(),
                                    "seconds": time.perf_counter() - start})
    return fitted


_LOADED: dict[tuple[str, str], ReferenceMap] = {}
"""Reference maps this process has loaded, by cache file and its record (which holds the file's
digest): a pool's worker measures chunk after chunk against the same map, and rebuilding one
recomputes its exact-neighbour affinities."""


def reference_map(root: str | Path, train: TrainConfig, coverage: CoverageConfig,
                  seeds: list[int] | None = None) -> ReferenceMap:
    """The reference t-SNE map of `coverage` (see `CoverageConfig.reference`) for `train`'s env,
    fitted once and cached under `root` by its `reference_identity`."""
    key = reference_identity(root, train, coverage, seeds)
    cache = ReferenceCache(root, train.env, config_hash(key))
    arrays = cache.load()
    if arrays is None:
        return _fit_reference(root, train, coverage, seeds, key, cache)
    loaded = (str(cache.table.resolve()), cache.info.read_text())
    if loaded not in _LOADED:
        _LOADED[loaded] = ReferenceMap.from_arrays(
            arrays["states"], arrays["embedding"], mean=arrays["mean"], scale=arrays["scale"],
            perplexity=arrays["perplexity"])
    return _LOADED[loaded]


def ensure_reference_map(root: str | Path, train: TrainConfig, coverage: CoverageConfig,
                         seeds: list[int] | None = None) -> None:
    """Fit and cache the reference map unless it is cached already (without loading it: a loaded
    map rebuilds its exact-neighbour affinities, seconds for 5000 states)."""
    key = reference_identity(root, train, coverage, seeds)
    cache = ReferenceCache(root, train.env, config_hash(key))
    if cache.load() is None:
        _fit_reference(root, train, coverage, seeds, key, cache)


def _tracker(train: TrainConfig, coverage: CoverageConfig, mode: str, seed: int,
             ref: ReferenceMap | None) -> CoverageTracker:
    reference = mode == "reference"
    return CoverageTracker(
        coverage.cell_size, mode=mode, seed=seed,
        max_embedded=train.states_per_batch if reference else coverage.per_batch_fit_states,
        reference=ref if reference else None, placement_iters=coverage.placement_iters)


def _measure_seed(seed: int, frame: pd.DataFrame, train: TrainConfig, coverage: CoverageConfig,
                  ref: ReferenceMap | None) -> tuple[list[dict], list[pd.DataFrame]]:
    """APC rows and embedding frames of one seed's batches, in every mode of `coverage`."""
    columns = state_columns(frame)
    if coverage.min_step:
        if "step" not in frame.columns:
            raise ValueError(f"min_step={coverage.min_step} needs each state's episode step: "
                             "train with TrainConfig(record_steps=True)")
        frame = frame[frame["step"].to_numpy() >= coverage.min_step]
    batches = [(int(ep), g) for ep, g in frame.groupby("episode", sort=True)]
    rows, embeddings = [], []
    for mode in coverage.modes:
        tracker = _tracker(train, coverage, mode, seed, ref)
        # same placements or fits, other lattices: the cell-size sensitivity
        extra = ({size: OccupancyGrid(size).expand(ref.embedding)
                  for size in coverage.extra_cell_sizes} if mode == "reference" else
                 {size: OccupancyGrid(size) for size in coverage.per_batch_cell_sizes})
        pending_q = np.empty(0)
        for episode, g in batches:
            tracker.add_batch(g[columns].to_numpy(np.float64))
            h = tracker.history[-1]
            outside = (ref.outside_share(g[columns].to_numpy(np.float64))
                       if mode == "reference" else np.nan)
            base = {"seed": seed, "episode": episode, "mode": mode, "carried": h.carried,
                    "outside": outside}
            rows.append({**base, "cell_size": coverage.cell_size, "apc": h.apc,
                         "occupied": h.occupied, "total": h.total})
            for size, grid in extra.items():
                if len(h.embedding):
                    grid.vote(h.embedding)
                rows.append({**base, "cell_size": size, "apc": grid.apc if grid.occupied else
                             np.nan, "occupied": grid.occupied, "total": grid.total})
            pending_q = np.concatenate([pending_q, g["q_first_action"].to_numpy()])
            if h.carried:
                continue
            q, pending_q = pending_q[h.indices], np.empty(0)
            if seed in coverage.embedding_seeds:
                embeddings.append(pd.DataFrame({
                    "seed": np.int64(seed), "episode": np.int64(episode), "mode": mode,
                    "x": h.embedding[:, 0], "y": h.embedding[:, 1], "q_first_action": q}))
    return rows, embeddings


def measure_chunk(root: str | Path, train: TrainConfig, coverage: CoverageConfig,
                  seeds: list[int], pool_seeds: list[int] | None = None,
                  job: str | None = None) -> list[int]:
    """APC of every stored batch of `seeds`, in each mode of `coverage`, written as a chunk
    (`pool_seeds`: the seeds a pooled reference pools, by default `seeds`). Each row also holds
    ``outside``: the share of the batch's states outside the reference cloud (reference mode).
    The manifest records the wall time and `job`, the pool task's id (`benchmarks/scaling.py`)."""
    import time

    start = time.perf_counter()
    store = RunStore.of(root, train)
    states, digests = store.states(seeds)
    pool_seeds = pool_seeds or seeds
    ref = (reference_map(root, train, coverage, pool_seeds) if "reference" in coverage.modes
           else None)
    rows, embeddings = [], []
    for seed, frame in states.groupby("seed", sort=True):
        seed_rows, seed_embeddings = _measure_seed(int(seed), frame, train, coverage, ref)
        rows += seed_rows
        embeddings += seed_embeddings
    embedding_frame = (pd.concat(embeddings, ignore_index=True) if embeddings
                       else pd.DataFrame(columns=EMBEDDING_COLUMNS))
    store.write_coverage_chunk(coverage_id(root, train, coverage, pool_seeds), seeds,
                               code_fingerprint("coverage"),
                               pd.DataFrame(rows), embedding_frame, digests,
                               timing={"seconds": time.perf_counter() - start, "job": job})
    return seeds


def _fit_size_run(root: str, train: TrainConfig, seed: int, size: int, tsne_seed: int,
                  cell_size: float) -> dict:
    """Final per-batch APC of one run with fits of `size` states and one t-SNE seed variant."""
    import time

    from replication.seeding import int_seed

    frame, _ = RunStore.of(root, train).states([seed])
    columns = state_columns(frame)
    tracker = CoverageTracker(cell_size, mode="per-batch", max_embedded=size,
                              seed=int_seed(seed, "fit-size", tsne_seed))
    start = time.perf_counter()
    batches = [g[columns].to_numpy(np.float64) for _, g in frame.groupby("episode", sort=True)]
    for batch in batches:
        tracker.add_batch(batch)
    return {"method": train.method, "seed": seed, "fit_states": size, "tsne_seed": tsne_seed,
            "apc": tracker.apc, "seconds_per_fit": (time.perf_counter() - start) / len(batches)}


def fit_size_sensitivity(root: str | Path, configs: dict[str, TrainConfig], seeds: list[int],
                         sizes: list[int], tsne_seeds: int, cell_size: float,
                         workers: int | None = None) -> pd.DataFrame:
    """Per-batch APC after the last batch for fits of each of `sizes` states, per method, seed
    and t-SNE seed variant (`tsne_seeds` of them: the subsample and the fit's random state), and
    the seconds per fit. Cached beside the first config's run, keyed by everything it reads."""
    from replication.experiment.store import read_parquet, write_parquet

    key = {"sizes": sorted(sizes), "tsne_seeds": tsne_seeds, "seeds": sorted(seeds),
           "cell_size": cell_size, "code": code_fingerprint("coverage"),
           "runs": {m: [c.hash, RunStore.of(root, c).seed_digests()] for m, c in configs.items()}}
    path = RunStore.of(root, next(iter(configs.values()))).dir / f"fit-size-{config_hash(key)}.parquet"
    if path.exists():
        return read_parquet(path)
    jobs = [(str(root), c, s, n, j, cell_size) for c in configs.values() for s in seeds
            for n in sorted(sizes) for j in range(tsne_seeds)]
    # the largest fits first, so that no worker is left with a 2000-state run at the end
    order = sorted(range(len(jobs)), key=lambda i: -jobs[i][3])
    frame = pd.DataFrame(_on_pool(_fit_size_run, jobs, workers, order))
    write_parquet(path, frame)
    return frame


def _on_pool(function: Any, jobs: list[tuple], workers: int | None,
             order: list[int] | None = None, desc: str | None = None) -> list:
    """``function(*job)`` for every job on the process's dask cluster
    (`replication.experiment.cluster.use_scheduler`) or a spawned process pool, submitted in
    `order` (default: as given), the results in the jobs' order; with `desc`, a progress bar of
    that name."""
    import contextlib
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from tqdm.auto import tqdm

    from replication.experiment import cluster

    order = list(range(len(jobs))) if order is None else order
    results: list = [None] * len(jobs)
    executor, _ = cluster.default()
    with (contextlib.nullcontext(executor) if executor is not None else ProcessPoolExecutor(
            max_workers=workers, mp_context=get_context("spawn"))) as pool:
        done = pool.map(function, *zip(*[jobs[i] for i in order]))
        for i, result in zip(order, tqdm(done, total=len(jobs), desc=desc, disable=desc is None)):
            results[i] = result
    return results


def _setting_run(root: str, train: TrainConfig, seed: int, setting: Any) -> list[dict]:
    """Final per-batch APC of one run's stored states under one t-SNE `setting`
    (`replication.studies.agent_coverage.Setting`), at each of its cell sides from the same fits. The
    tracker's seed is the run's, as in `measure_chunk`: the setting of the default values
    reproduces the per-batch pass."""
    frame, _ = RunStore.of(root, train).states([seed])
    columns = state_columns(frame)
    sizes = tuple(setting.cell_sizes)
    tracker = CoverageTracker(sizes[0], mode="per-batch", max_embedded=setting.fit_states,
                              seed=seed, perplexity=setting.perplexity,
                              tsne_kwargs={"n_iter": setting.n_iter})
    grids = {size: OccupancyGrid(size) for size in sizes[1:]}
    for _, g in frame.groupby("episode", sort=True):
        tracker.add_batch(g[columns].to_numpy(np.float64))
        embedding = tracker.history[-1].embedding
        for grid in grids.values():
            if len(embedding):
                grid.vote(embedding)
    apc = {sizes[0]: tracker.apc, **{size: grid.apc for size, grid in grids.items()}}
    return [{"method": train.method, "seed": seed, "setting": setting.label,
             "perplexity": setting.perplexity, "n_iter": setting.n_iter,
             "fit_states": setting.fit_states, "cell_size": size, "apc": apc[size]}
            for size in sizes]


def setting_sensitivity(root: str | Path, configs: dict[str, TrainConfig], seeds: list[int],
                        settings: tuple, workers: int | None = None,
                        progress: bool = True) -> pd.DataFrame:
    """Per-batch APC after the last batch of every run of `configs` on `seeds` under each t-SNE
    setting of `settings` (one row per method, seed, setting and cell side). Cached beside the
    first config's run, keyed by everything it reads; a failed or interrupted call writes
    nothing."""
    from dataclasses import asdict

    from replication.experiment.store import read_parquet, write_parquet

    key = {"settings": [asdict(s) for s in settings], "seeds": sorted(seeds),
           "code": code_fingerprint("coverage"),
           "runs": {m: [c.hash, RunStore.of(root, c).seed_digests()] for m, c in configs.items()}}
    path = RunStore.of(root, next(iter(configs.values()))).dir / f"settings-{config_hash(key)}.parquet"
    if path.exists():
        return read_parquet(path)
    jobs = [(str(root), c, s, setting) for setting in settings for c in configs.values()
            for s in sorted(seeds)]
    parts = _on_pool(_setting_run, jobs, workers, desc="sensitivity runs" if progress else None)
    frame = pd.DataFrame([row for part in parts for row in part])
    write_parquet(path, frame)
    return frame
