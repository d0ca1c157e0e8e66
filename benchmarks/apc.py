"""APC speed and accuracy benchmark: ``python benchmarks/apc.py [--quick]``.

Prints four tables, all measured in this one invocation on this machine:

1. seconds per batch of `CoverageTracker.add_batch` in both modes, for batches of 1k/5k/20k/50k
   states (4-D CartPole, 25-D highway-env), with the library's default ``max_embedded``;
2. the per-batch t-SNE fit: openTSNE's defaults against ours (`DEFAULT_TSNE`), time ratio and the
   APC of the same batches under both;
3. placement into a reference map: median placement (``prepare_partial``) against openTSNE's
   ``transform`` with 10/50/250 iterations, time and APC of the same batches;
4. the cost of one per-batch fit of 300, 1000 and 2000 states (the fit-size sensitivity).

CartPole states come from random-policy rollouts with starts spread over the box (the same
procedure as the engine's reference sample). highway-env steps at about 56 steps/s here, so the
25-D set is 1.5k real observations resampled with 1 % Gaussian jitter up to the batch size; the
timings depend on the number of points and dimensions, not on where they come from.
"""

from __future__ import annotations

import argparse
import time

import replication  # noqa: F401  (first: its code-path pins act before numpy loads)
import numpy as np
import openTSNE

from replication.coverage import DEFAULT_MAX_EMBEDDED, CoverageTracker, ReferenceMap

CELL = 2.0


def cartpole_states(n: int, seed: int) -> np.ndarray:
    """Random-policy CartPole states with starts uniform over the adapter's box (the procedure of
    the engine's reference sample)."""
    from replication.envs.adapters import make_cartpole
    from replication.envs.rollouts import random_rollout_states

    env, adapter = make_cartpole()
    return random_rollout_states(env, adapter, n, seed)


def highway_states(n: int, seed: int, real: int) -> np.ndarray:
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers the envs)

    env = gym.make("highway-fast-v0")
    r = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    pool = []
    while len(pool) < real:
        pool.append(np.asarray(obs, dtype=np.float64).ravel())
        obs, _, term, trunc, _ = env.step(int(r.integers(5)))
        if term or trunc:
            obs, _ = env.reset()
    pool = np.asarray(pool)
    idx = r.integers(len(pool), size=n)
    return pool[idx] + 0.01 * pool.std(0) * r.normal(size=(n, pool.shape[1]))


def timed(fn, *args, **kwargs):
    t = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t


def table(title: str, header: list[str], rows: list[list]) -> None:
    print(f"\n## {title}\n")
    print("| " + " | ".join(header) + " |")
    print("|" + "|".join("---" for _ in header) + "|")
    for row in rows:
        print("| " + " | ".join(f"{v:.3g}" if isinstance(v, float) else str(v) for v in row) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
    args = parser.parse_args()
    sizes = [500, 1000] if args.quick else [1000, 5000, 20000, 50000]
    n_ref = 1000 if args.quick else 5000
    n_fit = DEFAULT_MAX_EMBEDDED["per-batch"] // (4 if args.quick else 1)
    n_place = 500 if args.quick else 5000
    n_pool = max(max(sizes), 3 * n_fit, 3 * n_place)
    print(f"openTSNE {openTSNE.__version__}; cell size {CELL}; default max_embedded "
          f"{DEFAULT_MAX_EMBEDDED}; reference map of {n_ref} states")

    data = {
        "cartpole (4-D)": cartpole_states(n_ref + n_pool, 0),
        "highway (25-D)": highway_states(n_ref + n_pool, 0, 300 if args.quick else 1500),
    }

    # 1. seconds per batch, both modes, library defaults
    rows = []
    for name, states in data.items():
        reference, pool = states[:n_ref], states[n_ref:]
        ref_map, fit_s = timed(ReferenceMap.fit, reference, seed=0)
        rows.append([name, "reference map fit (once)", n_ref, fit_s, "-"])
        for n in sizes:
            tracker = CoverageTracker(CELL, mode="reference", seed=0, reference=ref_map)
            _, s = timed(tracker.add_batch, pool[:n])
            rows.append([name, "reference", n, s, tracker.history[-1].indices.size])
        for n in sizes:
            tracker = CoverageTracker(CELL, mode="per-batch", seed=0)
            _, s = timed(tracker.add_batch, pool[:n])
            rows.append([name, "per-batch", n, s, tracker.history[-1].indices.size])
    table("Seconds per batch (`add_batch`, default max_embedded)",
          ["states", "mode", "batch size", "seconds", "points embedded"], rows)

    # 2. per-batch fit: openTSNE defaults vs ours, same batches
    variants = {
        "openTSNE defaults": {"neighbors": "auto", "early_exaggeration_iter": 250, "n_iter": 500},
        "ours (exact kNN, 125+250 iters)": {},
        "ours + FFT gradients": {"negative_gradient_method": "fft"},
        "exact kNN, 250+500 iters": {"early_exaggeration_iter": 250, "n_iter": 500},
    }
    rows = []
    for name, states in data.items():
        batches = [states[n_ref + i * n_fit: n_ref + (i + 1) * n_fit] for i in range(3)]
        base_s = base_apc = None
        for label, kw in variants.items():
            tracker = CoverageTracker(CELL, mode="per-batch", seed=0, max_embedded=n_fit,
                                      tsne_kwargs=kw)
            t = time.perf_counter()
            for b in batches:
                tracker.add_batch(b)
            s = (time.perf_counter() - t) / len(batches)
            if base_s is None:
                base_s, base_apc = s, tracker.apc
            rows.append([name, label, s, base_s / s, tracker.apc, tracker.apc - base_apc])
    table(f"Per-batch fit of {n_fit} points (mean of 3 batches; APC after 3 batches)",
          ["states", "settings", "s / batch", "speed-up vs defaults", "APC", "APC - defaults"],
          rows)

    # 3. placement into a reference map: median vs transform
    rows = []
    for name, states in data.items():
        ref_map = ReferenceMap.fit(states[:n_ref], seed=0)
        batches = [states[n_ref + i * n_place: n_ref + (i + 1) * n_place] for i in range(3)]
        results = {}
        for iters in (250, 50, 10, 0):
            tracker = CoverageTracker(CELL, seed=0, reference=ref_map, placement_iters=iters,
                                      max_embedded=n_place)
            t = time.perf_counter()
            for b in batches:
                tracker.add_batch(b)
            results[iters] = ((time.perf_counter() - t) / len(batches), tracker.apc,
                              [h.apc for h in tracker.history])
        full = results[250]
        for iters, (s, apc, per_batch) in results.items():
            label = "median placement" if iters == 0 else f"transform, {iters} iters"
            worst = max(abs(a - b) for a, b in zip(per_batch, full[2]))
            rows.append([name, label, s, full[0] / s, apc, worst])
    table(f"Placing batches of {n_place} states into a reference map (3 batches)",
          ["states", "placement", "s / batch", "speed-up vs 250 iters", "APC after 3",
           "max |APC - 250 iters| over batches"], rows)

    # 4. the cost of a per-batch fit by its size (the fit-size sensitivity of 01_cartpole)
    rows = []
    for name, states in data.items():
        for size in ([100, 300] if args.quick else [300, 1000, 2000]):
            tracker = CoverageTracker(CELL, mode="per-batch", seed=0, max_embedded=size)
            _, s = timed(tracker.add_batch, states[n_ref:n_ref + size])
            rows.append([name, size, s])
    table("Per-batch fit by size (our settings, one fit)", ["states", "states fitted", "seconds"],
          rows)


if __name__ == "__main__":
    main()
