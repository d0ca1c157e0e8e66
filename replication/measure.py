"""The APC pass: from a run's stored states to APC per batch, in each embedding mode.

`reference_map` fits (once, cached in the store) the env's reference t-SNE map; `measure_chunk`
computes APC of every stored batch of some seeds under a `CoverageConfig` and writes it as a
coverage chunk of the run (`replication.store`), with the 2-D embeddings of the seeds the figures
show.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from replication.config import CoverageConfig, TrainConfig
from replication.coverage import CoverageTracker, OccupancyGrid, ReferenceMap
from replication.provenance import code_fingerprint, config_hash, git_commit, package_versions
from replication.store import ReferenceCache, RunStore, state_columns

__all__ = ["reference_map", "measure_chunk", "EMBEDDING_COLUMNS"]

EMBEDDING_COLUMNS = ["seed", "episode", "mode", "x", "y", "q_first_action"]


def reference_map(root: str | Path, train: TrainConfig, coverage: CoverageConfig) -> ReferenceMap:
    """The env's reference t-SNE map, fitted once on random-policy rollouts with starts uniform
    over the whole box and cached under `root` (keyed by the sample and the coverage code)."""
    key = {**coverage.reference_key(train), "code": code_fingerprint("coverage")}
    cache = ReferenceCache(root, train.env, config_hash(key))
    arrays = cache.load()
    if arrays is not None:
        return ReferenceMap.from_arrays(arrays["states"], arrays["embedding"], mean=arrays["mean"],
                                        scale=arrays["scale"], perplexity=arrays["perplexity"])
    from replication.rollouts import random_rollout_states

    if train.env == "cartpole":
        from replication.adapters import make_cartpole

        env, adapter = make_cartpole()
    else:
        from replication.highway import make_highway

        env, adapter = make_highway(train.env_id)
    states = random_rollout_states(env, adapter, coverage.reference_states, coverage.reference_seed)
    env.close()
    fitted = ReferenceMap.fit(states, seed=coverage.reference_seed)
    cache.save(fitted.to_arrays(), {"key": key, "git_commit": git_commit(),
                                    "versions": package_versions()})
    return fitted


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
    batches = [(int(ep), g) for ep, g in frame.groupby("episode", sort=True)]
    rows, embeddings = [], []
    for mode in coverage.modes:
        tracker = _tracker(train, coverage, mode, seed, ref)
        # same placements, other lattices: the cell-size sensitivity (reference mode)
        extra = {size: OccupancyGrid(size).expand(ref.embedding)
                 for size in coverage.extra_cell_sizes} if mode == "reference" else {}
        pending_q = np.empty(0)
        for episode, g in batches:
            tracker.add_batch(g[columns].to_numpy(np.float64))
            h = tracker.history[-1]
            base = {"seed": seed, "episode": episode, "mode": mode, "carried": h.carried}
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
                  seeds: list[int]) -> list[int]:
    """APC of every stored batch of `seeds`, in each mode of `coverage`, written as a chunk."""
    store = RunStore.of(root, train)
    states, digests = store.states(seeds)
    ref = reference_map(root, train, coverage) if "reference" in coverage.modes else None
    rows, embeddings = [], []
    for seed, frame in states.groupby("seed", sort=True):
        seed_rows, seed_embeddings = _measure_seed(int(seed), frame, train, coverage, ref)
        rows += seed_rows
        embeddings += seed_embeddings
    embedding_frame = (pd.concat(embeddings, ignore_index=True) if embeddings
                       else pd.DataFrame(columns=EMBEDDING_COLUMNS))
    store.write_coverage_chunk(coverage.hash, seeds, code_fingerprint("coverage"),
                               pd.DataFrame(rows), embedding_frame, digests)
    return seeds
