"""Where our exact t-SNE fit spends its time, and what a target ratio to openTSNE needs:
``python benchmarks/tsne_phases.py [--states 2000] [--target 4]``.

One per-batch fit's states (random-policy CartPole states, standardized, as
``benchmarks/tsne_descent.py`` draws them): openTSNE's fit and ours timed in this one run (same
affinities, `replication.coverage.DEFAULT_TSNE`), the affinities timed apart, then our descent's
iterations run kernel by kernel from Python (the tree, its traversal layout, the Z order, the
Barnes-Hut repulsion, the normalization and attraction, the update) on the fit's own initial
map, checked bitwise against `replication.fast.tsne_descent._descend` over the same iterations,
so the split times the same computation. Prints the shares and Amdahl's bound: the ratio if a
phase took no time at all.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import replication  # noqa: F401  (first: its code-path pins act before numpy loads)
import numpy as np
import openTSNE

from replication.coverage import DEFAULT_TSNE, _affinities, _effective_perplexity
from replication.fast import tsne_descent as td

sys.path.insert(0, str(Path(__file__).resolve().parent))
import tsne_descent as bench  # noqa: E402  (benchmarks/tsne_descent.py: the states, the fits)

PHASES = ("tree", "layout", "Z order", "repulsion", "normalization and attraction", "update")


def split_descent(y, P, gains, update, n_iter: int, rate: float, momentum: float,
                  min_gain: float, max_step_norm: float, theta: float,
                  seconds: dict) -> np.ndarray:
    """`td._descend`'s iterations kernel by kernel, adding each phase's seconds to `seconds`."""
    gradient = np.zeros_like(y)
    capacity = 4 * td._capacity(len(y))
    tree, stack = td._tree_arrays(capacity), np.zeros(capacity, np.int64)
    ctr, com, length, count, leaf, child, order, size, nodes, skip = tree
    sums, z = np.empty(len(y)), None
    for k in range(n_iter):
        t0 = time.perf_counter()
        if td._build_tree(y, ctr, com, length, count, leaf, child) < 0:
            raise RuntimeError("tree arrays too small: raise the capacity of this benchmark")
        t1 = time.perf_counter()
        m = td._thread(com, length, count, leaf, child, stack, order, size, nodes, skip)
        t2 = time.perf_counter()
        if k % td.REORDER == 0:  # as `td._descend` reorders
            z = td._morton_order(y, ctr[0], length[0])
        t3 = time.perf_counter()
        td._repulsions(y, z, nodes, skip, m, theta, gradient, sums)
        t4 = time.perf_counter()
        td._normalized_attraction(y, P.indptr, P.indices, P.data, gradient, sums)
        t5 = time.perf_counter()
        td._step(y, gradient, gains, update, rate, momentum, min_gain, max_step_norm)
        t6 = time.perf_counter()
        for phase, (a, b) in zip(PHASES, ((t0, t1), (t1, t2), (t2, t3), (t3, t4), (t4, t5),
                                          (t5, t6))):
            seconds[phase] += b - a
    return y


def _recorded_fit(x: np.ndarray, perplexity: float) -> tuple[float, list, bytes]:
    """Our fit, timed (affinities excluded, and computed afresh: a fit scales them by the
    exaggeration and back in place, which need not round back), with every compiled descent
    call's inputs and seconds recorded."""
    affinities = _affinities(x, perplexity, 1)
    calls, original = [], td.BarnesHutDescent._descend

    def recording(self, y, P, *args):
        calls.append([y.copy(), P.copy(), self.gains.copy(), self.update.copy(), args, 0.0])
        start = time.perf_counter()
        original(self, y, P, *args)
        calls[-1][5] = time.perf_counter() - start

    td.BarnesHutDescent._descend = recording
    try:
        start = time.perf_counter()
        embedding = td.TSNE(perplexity=perplexity, random_state=0, **DEFAULT_TSNE).fit(
            x, affinities=affinities)
        seconds = time.perf_counter() - start
    finally:
        td.BarnesHutDescent._descend = original
    return seconds, calls, np.asarray(embedding).tobytes()


def measure(n: int, fits: int) -> dict:
    """`fits` fits of each, alternating (medians of their seconds; phases summed, then scaled
    to the median descent)."""
    x = bench.cartpole_states(n, 0)
    bench.timed_fit(td.TSNE, bench.cartpole_states(50, 0), 0)  # compile, or load the cache
    perplexity = _effective_perplexity(n, 30.0)
    start = time.perf_counter()
    _affinities(x, perplexity, 1)
    t_affinities = time.perf_counter() - start
    theirs, ours, descend, seconds = [], [], [], dict.fromkeys(PHASES, 0.0)
    for _ in range(fits):
        t_theirs, their_map = bench.timed_fit(openTSNE.TSNE, x, 0)
        t_ours, calls, our_map = _recorded_fit(x, perplexity)
        if our_map != their_map:
            raise AssertionError("our fit differs from openTSNE's")
        theirs.append(t_theirs)
        ours.append(t_ours)
        descend.append(sum(c[5] for c in calls))
        y = None
        for entry, P, gains, update, args, _ in calls:
            if y is not None and y.tobytes() != entry.tobytes():
                raise AssertionError("the kernel-by-kernel descent differs from _descend")
            y = split_descent(entry.copy(), P.tocsr(), gains, update, *args, seconds)
        if y.tobytes() != our_map:
            raise AssertionError("the kernel-by-kernel descent differs from the fit")
    return {"n": n, "fits": fits, "iterations": sum(c[4][0] for c in calls),
            "affinities": t_affinities, "theirs": float(np.median(theirs)),
            "ours": float(np.median(ours)), "descend": float(np.median(descend)),
            "phases": seconds}


def text(found: dict, target: float) -> str:
    n, ours, theirs = found["n"], found["ours"], found["theirs"]
    descent = sum(found["phases"].values())
    ratio = theirs / ours
    gone = 100 * max(0.0, 1 - ratio / target)
    lines = [f"{n} states, {found['fits']} fits of each (medians), {found['iterations']} "
             "iterations (`DEFAULT_TSNE`: "
             f"{dict(DEFAULT_TSNE)}), openTSNE {openTSNE.__version__}, one thread. In this run: "
             f"openTSNE's fit {theirs:.3f} s, ours {ours:.3f} s, **{ratio:.2f}x** (affinities "
             f"excluded, as in `benchmarks/tsne_descent.py`); the affinities themselves "
             f"{found['affinities']:.3f} s. {target:g}x needs **{gone:.0f} %**"
             f" of our fit gone.\n",
             "| phase of our fit | seconds | share of our fit | the ratio if it took no time "
             "(Amdahl's bound) |", "|---|---|---|---|"]
    in_fit = found["descend"]  # the compiled descent calls' own time within the fit
    for phase, s in sorted(found["phases"].items(), key=lambda kv: -kv[1]):
        share = s / descent * in_fit / ours
        lines.append(f"| descent: {phase} | {share * ours:.3f} | {100 * share:.1f} % | "
                     f"{ratio / (1 - share):.2f}x |")
    rest = ours - in_fit
    lines.append(f"| everything else (initialization, two error evaluations, openTSNE's "
                 f"Python around them) | {rest:.3f} | {100 * rest / ours:.1f} % | "
                 f"{ratio / (1 - rest / ours):.2f}x |")
    return "\n".join(lines) + ("\n\nThe compiled descent (`_descend`, one call per phase of "
                               f"the fit) took {found['descend']:.3f} s of our fit; its "
                               "phases are "
                               "timed kernel by kernel from Python (`split_descent`, bitwise "
                               "the same map) and their shares of it stand for the seconds "
                               "above.\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=2000, help="states of the fit")
    parser.add_argument("--target", type=float, default=4.0, help="the ratio asked for")
    parser.add_argument("--fits", type=int, default=5, help="fits of each, alternating")
    args = parser.parse_args()
    if args.states < 100 or args.target <= 1 or args.fits < 1:
        parser.error(f"--states must be at least 100, --target above 1 and --fits positive, "
                     f"got {args.states}, {args.target} and {args.fits}")
    from replication.experiment.provenance import run_header

    print(run_header(" ".join(["python benchmarks/tsne_phases.py", *sys.argv[1:]])))
    print(text(measure(args.states, args.fits), args.target), end="")


if __name__ == "__main__":
    main()
