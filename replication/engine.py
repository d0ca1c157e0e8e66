"""The experiment engine: train seeds in chunks, store them, compute APC, resume what is missing.

``run_sweep([TrainConfig(...), ...], seeds)`` trains every (config, chunk of seeds) that has no
valid result yet, on a local process pool by default or on any ``concurrent.futures.Executor``
(a dask cluster's ``Client.get_executor()`` included), then computes APC of the stored batches
under a `CoverageConfig` and merges everything into the store (`replication.store`). A rerun
reuses finished chunks, so an interrupted sweep redoes only unfinished ones; a changed config
gets a new hash and never overwrites.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import pandas as pd

from replication.config import CoverageConfig, TrainConfig, as_dict
from replication.coverage import CoverageTracker, ReferenceMap
from replication.provenance import config_hash, git_commit, package_versions, write_json
from replication.seeding import stream
from replication.starts import StartStateSelector, UniformStartSelector
from replication.store import (RunStore, chunk_name, load_reference, read_parquet,
                               save_reference, write_parquet)

__all__ = ["run_sweep", "run", "train_chunk", "coverage_chunk", "reference_map", "make_selectors",
           "DATA"]

DATA = Path(__file__).resolve().parent.parent / "data"


def _task(config: TrainConfig, seeds: list[int]):
    from replication.tasks import make_task

    if config.env == "highway":
        return make_task("highway", seeds, env_id=config.env_id)
    return make_task(config.env, seeds)


def make_selectors(config: TrainConfig, adapter: Any, seeds: list[int]) -> list | None:
    """One start selector per seed for `config.method` (None: the env's own starts)."""
    if config.method == "baseline":
        return None
    if config.method == "coverage":
        return [StartStateSelector(adapter.low, adapter.high, adapter.root, config.rrt_step,
                                   config.sigma, config.start_epsilon, config.epsilon_decay,
                                   seed=stream(seed, "starts")) for seed in seeds]
    return [UniformStartSelector(adapter.low, adapter.high, seed=stream(seed, "starts"))
            for seed in seeds]


# ----------------------------------------------------------------------------- training


def train_chunk(config: TrainConfig, seeds: list[int], root: str | Path,
                progress: bool = False) -> list[int]:
    """Train `seeds` of `config` in lockstep and write their chunk files. Returns the seeds."""
    import torch

    from replication.dqn import train

    torch.set_num_threads(1)  # one core per worker; parallelism comes from the pool
    task = _task(config, seeds)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(seeds) * config.episodes, unit="episode",
                   desc=f"{config.env}/{config.method} seeds {min(seeds)}-{max(seeds)}")
    result = train(task, seeds, config.episodes, config.dqn,
                   selectors=make_selectors(config, task.adapter, seeds), k=config.k,
                   max_points=config.max_points, progress=bar.update if bar else None)
    if bar:
        bar.close()

    names = list(task.adapter.names)
    rows = result.episodes
    episodes = pd.DataFrame({
        "seed": np.array([r["seed"] for r in rows], dtype=np.int64),
        "episode": np.array([r["episode"] for r in rows], dtype=np.int64),
        "return": np.array([r["return"] for r in rows], dtype=np.float64),
        "length": np.array([r["length"] for r in rows], dtype=np.int64),
        "steps": np.array([r["steps"] for r in rows], dtype=np.int64),
        "explored": pd.array([r["explored"] for r in rows], dtype="boolean"),
        "start_epsilon": np.array([r["start_epsilon"] for r in rows], dtype=np.float64),
        "dqn_epsilon": np.array([r["dqn_epsilon"] for r in rows], dtype=np.float64),
    })
    starts = np.array([r["start"] for r in rows], dtype=np.float64)
    for j, name in enumerate(names):
        episodes[f"start_{name}"] = starts[:, j]
    episodes = episodes.sort_values(["seed", "episode"], kind="stable").reset_index(drop=True)

    parts = []
    for b in result.batches:
        part = pd.DataFrame(b["states"], columns=[f"s{j}" for j in range(b["states"].shape[1])])
        part.insert(0, "episode", np.int64(b["episode"]))
        part.insert(0, "seed", np.int64(b["seed"]))
        part["q_first_action"] = b["q_first_action"].astype(np.float64)
        parts.append(part)
    states = pd.concat(parts, ignore_index=True).sort_values(["seed", "episode"], kind="stable")

    networks: dict[str, Any] = {"seeds": torch.tensor(result.seeds)}
    for j in range(len(result.final_params[0])):
        networks[f"p{j}"] = torch.cat([p[j] for p in result.final_params])
    RunStore(root, config.env, config.method, config.hash).write_chunk(
        seeds, episodes, states.reset_index(drop=True), networks)
    return seeds


# ----------------------------------------------------------------------------- coverage


def reference_map(train: TrainConfig, coverage: CoverageConfig, root: str | Path) -> ReferenceMap:
    """The env's reference t-SNE map, fitted once on random-policy rollouts with starts uniform
    over the whole box (states no compared method produced) and cached under `root`."""
    key = coverage.reference_key(train)
    key_hash = config_hash(key)
    arrays = load_reference(root, train.env, key_hash)
    if arrays is not None:
        return ReferenceMap.from_arrays(arrays["states"], arrays["embedding"], mean=arrays["mean"],
                                        scale=arrays["scale"], perplexity=arrays["perplexity"])
    from replication.envs import make_cartpole, make_highway, random_rollout_states

    env, adapter = make_cartpole() if train.env == "cartpole" else make_highway(train.env_id)
    states = random_rollout_states(env, adapter, coverage.reference_states, coverage.reference_seed)
    env.close()
    fitted = ReferenceMap.fit(states, seed=coverage.reference_seed)
    save_reference(root, train.env, key_hash, fitted.to_arrays(),
                   {"key": key, "git_commit": git_commit(), "versions": package_versions()})
    return fitted


def coverage_chunk(train: TrainConfig, coverage: CoverageConfig, seeds: list[int],
                   root: str | Path) -> list[int]:
    """APC of every stored batch of `seeds`, in each mode of `coverage`, written as a chunk."""
    store = RunStore(root, train.env, train.method, train.hash)
    states = pd.concat([read_parquet(p) for p in sorted(store.chunks.glob("*.states.parquet"))])
    states = states[states["seed"].isin(seeds)]
    columns = [c for c in states.columns if c.startswith("s") and c[1:].isdigit()]
    ref = reference_map(train, coverage, root) if "reference" in coverage.modes else None
    apc_rows, embedding_parts = [], []
    for seed, frame in states.groupby("seed", sort=True):
        batches = [(int(ep), g) for ep, g in frame.groupby("episode", sort=True)]
        for mode in coverage.modes:
            tracker = CoverageTracker(
                coverage.cell_size, mode=mode, seed=int(seed),
                max_points=train.max_points if mode == "reference" else coverage.per_batch_max_points,
                reference=ref if mode == "reference" else None,
                placement_iters=coverage.placement_iters,
            )
            for episode, g in batches:
                tracker.add_batch(g[columns].to_numpy(np.float64))
                h = tracker.history[-1]
                apc_rows.append({"seed": int(seed), "episode": episode, "mode": mode,
                                 "apc": h.apc, "occupied": h.occupied, "total": h.total})
                if int(seed) in coverage.embedding_seeds:
                    embedding_parts.append(pd.DataFrame({
                        "seed": np.int64(seed), "episode": np.int64(episode), "mode": mode,
                        "x": h.embedding[:, 0], "y": h.embedding[:, 1],
                        "q_first_action": g["q_first_action"].to_numpy()[h.indices],
                    }))
    folder = store.coverage_dir(coverage.hash) / "chunks"
    name = chunk_name(seeds)
    embeddings = pd.concat(embedding_parts, ignore_index=True) if embedding_parts else \
        pd.DataFrame(columns=["seed", "episode", "mode", "x", "y", "q_first_action"])
    write_parquet(folder / f"{name}.embeddings.parquet", embeddings)
    write_parquet(folder / f"{name}.coverage.parquet", pd.DataFrame(apc_rows))
    return seeds


def _train_and_measure(train: TrainConfig, coverage: CoverageConfig | None, seeds: list[int],
                       root: str, progress: bool, need_training: bool) -> tuple[str, list[int]]:
    if need_training:
        train_chunk(train, seeds, root, progress=progress)
    if coverage is not None:
        coverage_chunk(train, coverage, seeds, root)
    return train.hash, seeds


# ----------------------------------------------------------------------------- sweeps


def _chunks(seeds: list[int], size: int) -> list[list[int]]:
    return [seeds[i:i + size] for i in range(0, len(seeds), size)]


def run_sweep(
    configs: Iterable[TrainConfig],
    seeds: list[int],
    *,
    coverage: CoverageConfig | None = CoverageConfig(),
    root: str | Path = DATA,
    executor: Executor | None = None,
    workers: int | None = None,
    chunk_size: int | None = None,
    progress: bool = True,
) -> dict[str, Path]:
    """Train and measure every config for `seeds`, reusing whatever is already stored.

    Seeds are split into chunks (by default ``ceil(len(seeds) / workers)`` per config) that run
    in parallel on `executor`, or on a local process pool of `workers` processes (default: the
    machine's cores). ``workers=1`` without an executor runs in this process with a per-episode
    progress bar. ``coverage=None`` skips APC. Returns ``{config hash: run directory}``.
    """
    configs = list(configs)
    seeds = sorted(set(int(s) for s in seeds))
    if not configs or not seeds:
        raise ValueError("run_sweep needs at least one config and one seed")
    root = str(root)
    workers = workers or os.cpu_count() or 1
    size = chunk_size or max(1, math.ceil(len(seeds) / workers))
    if coverage is not None and "reference" in coverage.modes:
        for env_config in {(c.env, c.env_id): c for c in configs}.values():
            reference_map(env_config, coverage, root)  # fit once, before the workers need it

    jobs = []
    for config in configs:
        store = RunStore(root, config.env, config.method, config.hash)
        store.write_config({"train": as_dict(config), "hash": config.hash,
                            "git_commit": git_commit(), "versions": package_versions()})
        trained = store.finished_seeds(config.episodes)
        measured = store.finished_coverage(coverage.hash) if coverage is not None else set(seeds)
        if coverage is not None:
            write_json(store.coverage_dir(coverage.hash) / "config.json",
                       {"coverage": as_dict(coverage), "hash": coverage.hash})
        untrained = [s for s in seeds if s not in trained]
        for chunk in _chunks(untrained, size):
            jobs.append((config, chunk, True))
        unmeasured = [s for s in seeds if s in trained and s not in measured]
        for chunk in _chunks(unmeasured, size):
            jobs.append((config, chunk, False))

    serial = executor is None and workers == 1
    if jobs:
        bar = None
        if progress and not serial:
            from tqdm.auto import tqdm

            bar = tqdm(total=sum(len(c) for _, c, _ in jobs), unit="seed", desc="sweep")
        if serial:
            for config, chunk, need in jobs:
                _train_and_measure(config, coverage, chunk, root, progress, need)
        else:
            pool = executor or ProcessPoolExecutor(max_workers=min(workers, len(jobs)),
                                                   mp_context=get_context("spawn"))
            try:
                futures = [pool.submit(_train_and_measure, config, coverage, chunk, root, False,
                                       need) for config, chunk, need in jobs]
                for future in as_completed(futures):
                    _, done = future.result()
                    if bar:
                        bar.update(len(done))
            finally:
                if executor is None:
                    pool.shutdown()
        if bar:
            bar.close()

    out = {}
    for config in configs:
        store = RunStore(root, config.env, config.method, config.hash)
        store.merge()
        if coverage is not None:
            store.merge_coverage(coverage.hash)
        out[config.hash] = store.dir
    return out


def run(config: TrainConfig, seeds: list[int], **kwargs: Any) -> Path:
    """`run_sweep` of one config; returns its run directory."""
    return run_sweep([config], seeds, **kwargs)[config.hash]


def load(config: TrainConfig, coverage: CoverageConfig | None = None,
         root: str | Path = DATA) -> dict[str, pd.DataFrame]:
    """The merged tables of a stored run: episodes, states and (with `coverage`) coverage and
    embeddings."""
    store = RunStore(root, config.env, config.method, config.hash)
    out = {kind: read_parquet(store.dir / f"{kind}.parquet") for kind in ("episodes", "states")}
    if coverage is not None:
        folder = store.coverage_dir(coverage.hash)
        for kind in ("coverage", "embeddings"):
            path = folder / f"{kind}.parquet"
            if path.exists():
                out[kind] = read_parquet(path)
    return out
