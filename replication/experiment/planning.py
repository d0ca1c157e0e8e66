"""What a sweep still has to do: the (config, seed) runs not yet trained and those not yet
measured under a coverage config, cut into chunks (`split`), and the merges of what is done.
Every decision reads the store (`replication.experiment.store`), so a rerun plans only what is
missing.
"""

from __future__ import annotations

from typing import Iterable

from replication.experiment.config import CoverageConfig, TrainConfig, as_dict, lockstep_key
from replication.experiment.measure import coverage_id, ensure_reference_map, reference_identity
from replication.experiment.provenance import (code_fingerprint, config_hash, git_commit,
                                               package_versions, write_json)
from replication.experiment.store import ReferenceCache, RunStore
from replication.experiment.training import Part

__all__ = ["trained_where", "parts_of", "split", "plan_training", "write_coverage_config", "unmeasured",
           "plan_measuring", "reference_fits", "merge_training", "merge_coverage"]


def parts_of(pairs: Iterable[tuple[TrainConfig, int]]) -> list[Part]:
    """(config, seed) pairs as parts per config, configs in their first-appearance order."""
    parts: dict[int, Part] = {}
    for config, seed in pairs:
        parts.setdefault(id(config), (config, []))[1].append(seed)
    return list(parts.values())


def split(pairs: list[tuple[TrainConfig, int]], size: int) -> list[list[Part]]:
    """Pieces of at most `size` (config, seed) pairs, as parts per config, each config's seeds
    spread evenly over the pieces: the pairs are ordered by their position within their config
    (the seed's rank over the config's count) before they are cut, so that with 2 workers each
    chunk holds half of every method's seeds. Methods differ in cost per run (DESSCA's buffer,
    coverage's episode lengths), and consecutive pieces gave one worker the costly methods."""
    keyed = sorted((((2 * rank + 1) / (2 * len(seeds)), order, config, seed)
                    for order, (config, seeds) in enumerate(parts_of(pairs))
                    for rank, seed in enumerate(seeds)), key=lambda item: item[:2])
    return [parts_of((config, seed) for _, _, config, seed in
                   sorted(keyed[start:start + size], key=lambda item: item[1]))
            for start in range(0, len(keyed), size)]


def plan_training(configs: list[TrainConfig], seeds: list[int], root: str,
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


def write_coverage_config(config: TrainConfig, seeds: list[int], coverage: CoverageConfig,
                           root: str) -> None:
    store, cid = RunStore.of(root, config), coverage_id(root, config, coverage, seeds)
    write_json(store.coverage_dir(cid) / "config.json",
               {"coverage": as_dict(coverage), "hash": coverage.hash, "id": cid,
                "code": code_fingerprint("coverage")})


def unmeasured(config: TrainConfig, seeds: list[int], coverage: CoverageConfig, root: str,
                reuse_stale: bool, pool_seeds: list[int]) -> list[tuple[TrainConfig, int]]:
    """The (config, seed) pairs of trained `seeds` that have no valid APC under `coverage`
    (`pool_seeds`: the sweep's seeds, which a pooled reference pools)."""
    store = RunStore.of(root, config)
    measured = store.finished_coverage(coverage_id(root, config, coverage, pool_seeds),
                                       code_fingerprint("coverage"), store.seed_digests(),
                                       reuse_stale)
    return [(config, s) for s in seeds if s not in measured]


def plan_measuring(configs: list[TrainConfig], seeds: list[int], coverage: CoverageConfig,
                    root: str, reuse_stale: bool) -> list[tuple[TrainConfig, int]]:
    """The (config, seed) pairs still to measure under `coverage` (every env's reference map is
    fitted here, once, before the workers need it)."""
    to_measure = []
    for config in configs:
        if "reference" in coverage.modes:
            ensure_reference_map(root, config, coverage, seeds)
        write_coverage_config(config, seeds, coverage, root)
        to_measure += unmeasured(config, seeds, coverage, root, reuse_stale, seeds)
    return to_measure


def reference_fits(configs: list[TrainConfig], coverage: CoverageConfig,
                    root: str) -> list[TrainConfig]:
    """One config per distinct reference map that `coverage` needs and the cache lacks (none for
    per-batch APC alone)."""
    if "reference" not in coverage.modes:
        return []
    fits: dict[str, TrainConfig] = {}
    for config in configs:
        key = config_hash(reference_identity(root, config, coverage))
        if key not in fits and ReferenceCache(root, config.env, key).load() is None:
            fits[key] = config
    return list(fits.values())


def merge_training(configs: list[TrainConfig], root: str, reuse_stale: bool) -> None:
    for config in configs:
        RunStore.of(root, config).merge(code_fingerprint("training"), reuse_stale)


def merge_coverage(configs: list[TrainConfig], seeds: list[int], coverage: CoverageConfig,
                    root: str, reuse_stale: bool) -> None:
    for config in configs:
        RunStore.of(root, config).merge_coverage(coverage_id(root, config, coverage, seeds),
                                                 code_fingerprint("coverage"), reuse_stale)


def trained_where(configs: list[TrainConfig], root: str) -> str:
    """Where and when the stored runs of `configs` were trained: the store and the dates of
    their chunks (a sweep that trains nothing says so, so that a reused run is not mistaken for
    none)."""
    import datetime

    stamps = [p.stat().st_mtime for c in configs
              for p in RunStore.of(root, c).chunks.glob("*.json")]
    if not stamps:
        return f"in {root}"
    day = [datetime.datetime.fromtimestamp(t).strftime("%Y-%m-%d %H:%M") for t in
           (min(stamps), max(stamps))]
    when = day[0] if day[0] == day[1] else f"{day[0]} to {day[1]}"
    return f"trained {when}, stored in {root}"
