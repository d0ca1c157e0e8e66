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
from replication.coverage import CoverageTracker, OccupancyGrid, ReferenceMap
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


Part = tuple[TrainConfig, list[int]]
"""A config and some of its seeds."""

_START_FIELDS = ("method", "rrt_step", "sigma", "start_epsilon", "epsilon_decay")


def lockstep_key(config: TrainConfig) -> str:
    """Configs with equal keys differ only in how starts are chosen, so their seeds can train
    side by side in one lockstep run."""
    data = as_dict(config)
    for name in _START_FIELDS:
        data.pop(name)
    return config_hash(data)


def train_chunk(parts: list[Part], root: str | Path, progress: bool = False) -> list[Part]:
    """Train every (config, seeds) part in one lockstep run and write each part's chunk files.

    All parts must share a `lockstep_key` (env, episodes, k, max_points, DQN); their methods may
    differ. Seeds are independent, so a seed's results do not depend on its company.
    """
    import torch

    from replication.dqn import train

    keys = {lockstep_key(config) for config, _ in parts}
    if len(keys) != 1:
        raise ValueError("parts of one chunk must differ only in their start method")
    torch.set_num_threads(1)  # one core per worker; parallelism comes from the pool
    base = parts[0][0]
    seeds = [s for _, part_seeds in parts for s in part_seeds]
    task = _task(base, seeds)
    selectors: list = []
    for config, part_seeds in parts:
        selectors += make_selectors(config, task.adapter, part_seeds) or [None] * len(part_seeds)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(seeds) * base.episodes, unit="episode",
                   desc=", ".join(f"{c.method} {min(p)}-{max(p)}" for c, p in parts))
    result = train(task, seeds, base.episodes, base.dqn, selectors=selectors, k=base.k,
                   max_points=base.max_points, progress=bar.update if bar else None)
    if bar:
        bar.close()

    offset = 0
    for config, part_seeds in parts:
        slots = range(offset, offset + len(part_seeds))
        offset += len(part_seeds)
        rows = [r for r in result.episodes if r["slot"] in slots]
        batches = [b for b in result.batches if b["slot"] in slots]
        episodes = _episodes_frame(rows, list(task.adapter.names))
        states = _states_frame(batches)
        networks: dict[str, Any] = {"seeds": torch.tensor(part_seeds)}
        for j in range(len(result.final_params[0])):
            networks[f"p{j}"] = torch.cat([result.final_params[i][j] for i in slots])
        RunStore.of(root, config).write_chunk(
            part_seeds, episodes, states, networks)
    return parts


def _episodes_frame(rows: list[dict], names: list[str]) -> pd.DataFrame:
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
    return episodes.sort_values(["seed", "episode"], kind="stable").reset_index(drop=True)


def _states_frame(batches: list[dict]) -> pd.DataFrame:
    parts = []
    for b in batches:
        part = pd.DataFrame(b["states"], columns=[f"s{j}" for j in range(b["states"].shape[1])])
        part.insert(0, "episode", np.int64(b["episode"]))
        part.insert(0, "seed", np.int64(b["seed"]))
        part["q_first_action"] = b["q_first_action"].astype(np.float64)
        parts.append(part)
    states = pd.concat(parts, ignore_index=True)
    return states.sort_values(["seed", "episode"], kind="stable").reset_index(drop=True)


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
    store = RunStore.of(root, train)
    states = pd.concat([pd.read_parquet(p, engine="pyarrow", filters=[("seed", "in", seeds)])
                        for p in sorted(store.chunks.glob("*.states.parquet"))])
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
            # same placements, other lattices: the cell-size sensitivity (reference mode)
            extra = {size: OccupancyGrid(size).expand(ref.embedding)
                     for size in coverage.extra_cell_sizes} if mode == "reference" else {}
            for episode, g in batches:
                tracker.add_batch(g[columns].to_numpy(np.float64))
                h = tracker.history[-1]
                apc_rows.append({"seed": int(seed), "episode": episode, "mode": mode,
                                 "cell_size": coverage.cell_size, "apc": h.apc,
                                 "occupied": h.occupied, "total": h.total})
                for size, grid in extra.items():
                    grid.vote(h.embedding)
                    apc_rows.append({"seed": int(seed), "episode": episode, "mode": mode,
                                     "cell_size": size, "apc": grid.apc,
                                     "occupied": grid.occupied, "total": grid.total})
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


def _train_and_measure(parts: list[Part], coverage: CoverageConfig | None, root: str,
                       progress: bool, need_training: bool) -> list[Part]:
    if need_training:
        train_chunk(parts, root, progress=progress)
    if coverage is not None:
        for config, seeds in parts:
            coverage_chunk(config, coverage, seeds, root)
    return parts


# ----------------------------------------------------------------------------- sweeps


def _split(pairs: list[tuple[TrainConfig, int]], size: int) -> list[list[Part]]:
    """Consecutive pieces of at most `size` (config, seed) pairs, as parts per config."""
    jobs = []
    for start in range(0, len(pairs), size):
        parts: list[Part] = []
        for config, seed in pairs[start:start + size]:
            if parts and parts[-1][0] is config:
                parts[-1][1].append(seed)
            else:
                parts.append((config, [seed]))
        jobs.append(parts)
    return jobs


def run_sweep(
    configs: Iterable[TrainConfig],
    seeds: Iterable[int],
    *,
    coverage: CoverageConfig | None = CoverageConfig(),
    root: str | Path = DATA,
    executor: Executor | None = None,
    workers: int | None = None,
    chunk_size: int | None = None,
    progress: bool = True,
) -> dict[str, Path]:
    """Train and measure every config for `seeds`, reusing whatever is already stored.

    The (config, seed) runs still missing are split into chunks that train in lockstep, configs
    that differ only in their start method side by side; by default the runs of each lockstep
    group are split evenly over `workers` processes (default: the machine's cores), or
    `chunk_size` runs per chunk. Chunks run on `executor` (any ``concurrent.futures.Executor``)
    or on a local process pool; ``workers=1`` without an executor runs in this process with a
    per-episode progress bar. ``coverage=None`` skips APC. Returns ``{config hash: run dir}``.
    """
    configs = list(configs)
    seeds = sorted(set(int(s) for s in seeds))
    if not configs or not seeds:
        raise ValueError("run_sweep needs at least one config and one seed")
    if len({c.hash for c in configs}) != len(configs):
        raise ValueError("run_sweep got the same config twice")
    root = str(root)
    workers = workers or os.cpu_count() or 1
    if coverage is not None and "reference" in coverage.modes:
        for env_config in {(c.env, c.env_id): c for c in configs}.values():
            reference_map(env_config, coverage, root)  # fit once, before the workers need it

    to_train: dict[str, list[tuple[TrainConfig, int]]] = {}
    to_measure: list[tuple[TrainConfig, int]] = []
    for config in configs:
        store = RunStore.of(root, config)
        store.write_config({"train": as_dict(config), "hash": config.hash,
                            "git_commit": git_commit(), "versions": package_versions()})
        trained = store.finished_seeds(config.episodes)
        measured = store.finished_coverage(coverage.hash) if coverage is not None else set(seeds)
        if coverage is not None:
            write_json(store.coverage_dir(coverage.hash) / "config.json",
                       {"coverage": as_dict(coverage), "hash": coverage.hash})
        group = to_train.setdefault(lockstep_key(config), [])
        group += [(config, s) for s in seeds if s not in trained]
        to_measure += [(config, s) for s in seeds if s in trained and s not in measured]
    jobs = []
    for pairs in to_train.values():
        size = chunk_size or max(1, math.ceil(len(pairs) / workers))
        jobs += [(parts, True) for parts in _split(pairs, size)]
    size = chunk_size or max(1, math.ceil(len(to_measure) / workers))
    jobs += [(parts, False) for parts in _split(to_measure, size)]

    serial = executor is None and workers == 1
    if jobs:
        bar = None
        if progress and not serial:
            from tqdm.auto import tqdm

            bar = tqdm(total=sum(len(s) for parts, _ in jobs for _, s in parts), unit="run",
                       desc="sweep")
        if serial:
            for parts, need in jobs:
                _train_and_measure(parts, coverage, root, progress, need)
        else:
            pool = executor or ProcessPoolExecutor(max_workers=min(workers, len(jobs)),
                                                   mp_context=get_context("spawn"))
            try:
                futures = [pool.submit(_train_and_measure, parts, coverage, root, False, need)
                           for parts, need in jobs]
                for future in as_completed(futures):
                    done = future.result()
                    if bar:
                        bar.update(sum(len(s) for _, s in done))
            finally:
                if executor is None:
                    pool.shutdown()
        if bar:
            bar.close()

    out = {}
    for config in configs:
        store = RunStore.of(root, config)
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
    store = RunStore.of(root, config)
    out = {kind: read_parquet(store.dir / f"{kind}.parquet") for kind in ("episodes", "states")}
    if coverage is not None:
        folder = store.coverage_dir(coverage.hash)
        for kind in ("coverage", "embeddings"):
            path = folder / f"{kind}.parquet"
            if path.exists():
                out[kind] = read_parquet(path)
    return out
