"""Training one chunk: a lockstep run of every part's seeds (`train_learner`, the registered
learner on an env's vectorized task), its greedy evaluations, and the chunk files it writes
(`train_chunk`). What the engine schedules on a pool (`replication.experiment.engine`).
"""

from __future__ import annotations

import contextlib
import time
from pathlib import Path
from typing import Any

import numpy as np

from replication.envs.greedy import evaluate_snapshots, greedy_frame
from replication.envs.registry import env_spec
from replication.experiment.config import TrainConfig, lockstep_key
from replication.experiment.progress import bar
from replication.experiment.provenance import code_fingerprint, config_hash
from replication.experiment.store import RunStore, episodes_frame, states_frame
from replication.methods import make_selectors

__all__ = ["Part", "task_of", "train_learner", "train_chunk", "flushed_denormals", "flushing",
           "job_id"]

Part = tuple[TrainConfig, list[int]]
"""A config and some of its seeds."""


def task_of(config: TrainConfig, seeds: list[int]):
    return env_spec(config.env).task(seeds, config.env_id)


def flushing() -> bool:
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

    before = flushing()
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(before)


def train_learner(task: Any, seeds: list[int], episodes: int, dqn: Any, *, k: int,
              states_per_batch: int, k_steps: int = 0, record_steps: bool = False,
              record_episodes: bool = False,
              selectors: list | None = None,
              max_steps: int | None = None, eval_every: int = 0, eval_every_steps: int = 0,
              progress: Any = None, learner: str = "dqn") -> tuple[Any, list[dict], list[dict]]:
    """The registered `learner` (`replication.experiment.lockstep.register_learner`; ``dqn``:
    `StackedDQN` with `dqn`) trained on `task` by `run_lockstep` for `episodes` episodes or `max_steps`
    env steps, every episode's start from `selectors` (one per seed; None entries or None: the
    env's own starts), visited states recorded every `k` episodes (or `k_steps` env steps; with
    `record_steps` each with its step in its episode, with `record_episodes` its episode), the
    networks snapshotted every `eval_every` episodes or `eval_every_steps` env steps (both 0:
    never). Returns the `LockstepResult`, the recorded batches and the snapshots."""
    from replication.experiment.lockstep import (SelectorStarts, Snapshots, StateRecorder,
                                                 learner_spec, run_lockstep)

    spec = learner_spec(learner)
    agent = spec.make(seeds, task.obs_dim, task.n_actions, dqn)
    recorder = StateRecorder(seeds, k, episodes, states_per_batch, spec.q_values, k_steps=k_steps,
                             record_steps=record_steps, record_episodes=record_episodes)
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
    task = task_of(base, seeds)
    selectors: list = []
    for config, part_seeds in parts:
        selectors += make_selectors(config, task.adapter, part_seeds) or [None] * len(part_seeds)
    total = len(seeds) * base.episodes if base.env_steps is None else None
    shown = bar(progress, total, "episode", ", ".join(f"{c.method} {min(p)}-{max(p)}"
                                                      for c, p in parts))
    result, batches, taken = train_learner(
        task, seeds, base.episodes, base.dqn, k=base.k, states_per_batch=base.states_per_batch,
        k_steps=base.k_steps, record_steps=base.record_steps,
        record_episodes=base.record_episodes,
        selectors=selectors, max_steps=base.env_steps, eval_every=base.eval_every,
        eval_every_steps=base.eval_every_steps, learner=base.learner,
        progress=shown.update if shown is not None else None)
    if shown is not None:
        shown.close()
    spec = env_spec(base.env)
    greedy = (evaluate_snapshots(spec.greedy, taken, base.eval_episodes,
                                 env_id=base.env_id if spec.env_ids else None) if taken else [])
    return task, result, batches, greedy, best_snapshots(taken, greedy, base.keep_best)


def best_snapshots(taken: list[dict], greedy: list[dict], selection: int) -> dict[int, list]:
    """index -> the weights of its best snapshot: the first with the highest mean return over
    its first `selection` evaluation episodes (`TrainConfig.keep_best`; 0: none kept). A seed
    that never reached an evaluation has no entry: `train_chunk` stores its final weights."""
    if selection < 1:
        return {}
    scores: dict[tuple[int, int], list[float]] = {}
    for g in greedy:
        if g["eval"] < selection:
            scores.setdefault((g["index"], g["episode"], g["steps"]), []).append(g["return"])
    best: dict[int, tuple[float, list]] = {}
    for t in taken:  # in the order taken: a later tie does not replace the first
        score = float(np.mean(scores[t["index"], t["episode"], t["steps"]]))
        if t["index"] not in best or score > best[t["index"]][0]:
            best[t["index"]] = (score, t["params"])
    return {i: params for i, (_, params) in best.items()}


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
    task, result, batches, greedy, best = _train(parts, progress)
    timing = {"seconds": time.perf_counter() - start, "job": job_id(parts)}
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
            if config.keep_best:
                networks[f"best_p{j}"] = torch.cat([best.get(i, result.final_params[i])[j]
                                                    for i in sorted(indices)])
        RunStore.of(root, config).write_chunk(
            part_seeds, code, episodes_frame(rows, list(task.adapter.names)),
            states_frame(chunk_batches), networks, chunk_greedy, timing=timing)
    return parts


def job_id(parts: list[Part]) -> str:
    """The id of one pool task, the same in the manifest of each part it wrote: the parts' config
    hashes and seeds (`benchmarks/scaling.py` groups a task's parts by it)."""
    return config_hash([[config.hash, sorted(int(s) for s in seeds)] for config, seeds in parts])
