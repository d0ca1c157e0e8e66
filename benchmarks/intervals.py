"""Which interval holds its level at a study's n: ``python benchmarks/intervals.py [--n 20]
[--datasets 1000]``.

Coverage of the 95 % interval of the paired percent increase of two means (the studies'
"increase" column) at `n` seeds, over simulated datasets whose true increase is known, for the
percentile bootstrap (the first three studies'), BCa (scipy's) and the studentized bootstrap
(`replication.analysis.stats.studentized_bootstrap`, the later studies'). The data: normal
(APC-like), lognormal with a moderate and a heavy skew, and a bimodal mix (CartPole returns:
runs near the 500 ceiling or far below it).
"""

from __future__ import annotations

import argparse

import numpy as np


def _datasets(rng: np.random.Generator, n: int) -> dict:
    """name -> (draw of (treatment, control), the true percent increase)."""
    bimodal = lambda p: np.where(rng.random(n) < p, 480.0, 60.0) + rng.normal(0, 20, n)  # noqa: E731
    return {
        "normal, sd 8 % of the mean": (lambda: (rng.normal(55, 4, n), rng.normal(50, 4, n)), 10.0),
        "lognormal, sigma 1": (lambda: (rng.lognormal(0.1, 1, n), rng.lognormal(0, 1, n)),
                               100 * (np.exp(0.1) - 1)),
        "lognormal, sigma 1.5": (lambda: (rng.lognormal(0.1, 1.5, n), rng.lognormal(0, 1.5, n)),
                                 100 * (np.exp(0.1) - 1)),
        "bimodal, 60 % vs 50 % near 480": (lambda: (bimodal(0.6), bimodal(0.5)),
                                           100 * ((0.6 * 480 + 0.4 * 60) / 270 - 1)),
    }


def coverage(n: int, datasets: int, resamples: int, seed: int = 0) -> list[dict]:
    """Per kind of data and interval: the share of datasets whose interval holds the truth."""
    import replication  # noqa: F401  (the pinned code paths)
    from replication.analysis import stats

    rng, rows = np.random.default_rng(seed), []
    for name, (draw, truth) in _datasets(rng, n).items():
        held = {"percentile": 0, "BCa": 0, "studentized": 0}
        for i in range(datasets):
            t, c = draw()
            for method, interval in (("percentile", stats.paired_bootstrap),
                                     ("studentized", stats.studentized_bootstrap)):
                r = interval(t, c, resamples=resamples, seed=i)
                held[method] += r["low"] <= truth <= r["high"]
            held["BCa"] += _bca_holds(t, c, truth, resamples, i)
        rows.append({"data": name, **{m: k / datasets for m, k in held.items()}})
    return rows


def _bca_holds(t: np.ndarray, c: np.ndarray, truth: float, resamples: int, seed: int) -> bool:
    from scipy.stats import bootstrap

    def percent(x, y, axis=-1):
        return 100 * (x.mean(axis=axis) - y.mean(axis=axis)) / np.abs(y.mean(axis=axis))

    ci = bootstrap((t, c), percent, paired=True, vectorized=True, n_resamples=resamples,
                   method="BCa", random_state=np.random.default_rng(seed)).confidence_interval
    return bool(ci.low <= truth <= ci.high)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="+", default=[20, 50], help="seeds per method")
    parser.add_argument("--datasets", type=int, default=1000)
    parser.add_argument("--resamples", type=int, default=2000)
    args = parser.parse_args()
    print("| data | seeds per method, paired | percentile | BCa | studentized |")
    print("|---|---|---|---|---|")
    for n in args.n:
        for r in coverage(n, args.datasets, args.resamples):
            print(f"| {r['data']} | {n} | {r['percentile']:.3f} | {r['BCa']:.3f} | "
                  f"{r['studentized']:.3f} |")
    print(f"\nCoverage of the 95 % interval of the paired percent increase of two means over "
          f"{args.datasets} simulated datasets each ({args.resamples} resamples per interval; "
          "the Monte Carlo standard error of a coverage near 0.95 is about "
          f"{np.sqrt(0.95 * 0.05 / args.datasets):.3f}). `python benchmarks/intervals.py`.")


if __name__ == "__main__":
    main()
