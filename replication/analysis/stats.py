"""Statistics over runs, as pure functions of ``(runs, ...)`` arrays (rliable style)."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.stats import bootstrap

__all__ = ["mean_band", "percent_increase", "probability_of_improvement",
           "paired_percent_increase", "paired_probability_of_improvement", "paired_effect",
           "MIN_BOOTSTRAP_RUNS", "sign_flip_test", "holm", "crossed_bootstrap", "paired_bootstrap",
           "magnitude_verdict", "normalized_score", "MAGNITUDE_VERDICTS",
           "minimum_detectable_effect", "equivalence", "iqm", "iqm_interval",
           "performance_profile", "studentized_bootstrap", "non_inferiority",
           "probability_of_improvement_interval", "non_inferiority_power", "seeds_for_effect"]

N_RESAMPLES = 5000


def _check_runs(values: Any, what: str, ndim: int) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != ndim:
        raise ValueError(f"{what} must have {ndim} dimension(s) (runs first), got {values.shape}")
    if values.shape[0] < 2:
        raise ValueError(f"{what} needs at least 2 runs for an interval, got {values.shape[0]}")
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{what} holds non-finite values")
    return values


def mean_band(values: Any, confidence: float = 0.95, seed: int = 0) -> dict[str, np.ndarray]:
    """Mean over runs of `values` (runs, T) with a bootstrap percentile interval of the mean and
    the standard deviation, each of shape (T,)."""
    values = _check_runs(values, "values", 2)
    ci = bootstrap((values,), np.mean, axis=0, vectorized=True, n_resamples=N_RESAMPLES,
                   confidence_level=confidence, method="percentile", random_state=seed)
    mean = values.mean(axis=0)
    sd = values.std(axis=0, ddof=1)
    low, high = ci.confidence_interval
    # a constant column has a degenerate interval (scipy returns nan): the mean itself
    low = np.where(np.isfinite(low), low, mean)
    high = np.where(np.isfinite(high), high, mean)
    return {"mean": mean, "low": low, "high": high, "sd": sd}


def percent_increase(treatment: Any, control: Any, confidence: float = 0.95,
                     seed: int = 0) -> dict[str, float]:
    """100 * (mean(treatment) - mean(control)) / |mean(control)| over independent runs (runs,),
    with a bootstrap interval resampling both groups. Dividing by the magnitude keeps the sign
    meaning "higher": with negative rewards (MountainCar's -200 floor) a treatment mean of -150
    against -200 is +25 %, not -25 %."""
    treatment = _check_runs(treatment, "treatment", 1)
    control = _check_runs(control, "control", 1)
    if control.mean() == 0:
        raise ValueError("the control's mean is 0: a percentage increase is undefined")

    def statistic(t, c, axis=-1):
        return 100 * (t.mean(axis=axis) - c.mean(axis=axis)) / np.abs(c.mean(axis=axis))

    ci = bootstrap((treatment, control), statistic, vectorized=True, n_resamples=N_RESAMPLES,
                   confidence_level=confidence, method="percentile", random_state=seed)
    estimate = float(statistic(treatment, control))
    low, high = float(ci.confidence_interval.low), float(ci.confidence_interval.high)
    low, high, method = _degenerate(low, high, estimate, "bootstrap")
    return {"estimate": estimate, "low": low, "high": high,
            "n_treatment": int(len(treatment)), "n_control": int(len(control)),
            "interval": method, "pairing": "unpaired"}


def _degenerate(low: float, high: float, estimate: float, method: str) -> tuple:
    """An interval whose resamples were all equal (scipy's nan, or zero width) has no width to
    judge by: it is reported as ``interval: "degenerate"`` around the estimate, never as an
    interval that excludes 0."""
    if not (np.isfinite(low) and np.isfinite(high)) or low == high:
        return estimate, estimate, "degenerate"
    return low, high, method


def probability_of_improvement(treatment: Any, control: Any) -> float:
    """P(X > Y) for X a treatment run and Y a control run, ties counting one half: the share of
    run pairs in which the treatment beats the control."""
    treatment = np.asarray(treatment, dtype=np.float64)[:, None]
    control = np.asarray(control, dtype=np.float64)[None, :]
    if treatment.size == 0 or control.size == 0:
        raise ValueError("probability_of_improvement needs runs in both groups")
    return float(np.mean((treatment > control) + 0.5 * (treatment == control)))


MIN_BOOTSTRAP_RUNS = 10
"""Fewest runs for which a 95 % percentile-bootstrap interval is printed: with n runs there are
only C(2n-1, n) distinct resamples (10 with 3 runs), too few for a 2.5 % tail."""


def paired_percent_increase(treatment: Any, control: Any, confidence: float = 0.95,
                            seed: int = 0) -> dict[str, Any]:
    """100 * (mean(treatment) - mean(control)) / |mean(control)| over runs paired by seed (row i
    of both comes from the same seed: same initial weights and streams); positive means higher,
    whatever the control's sign (see `percent_increase`).

    With at least `MIN_BOOTSTRAP_RUNS` pairs the interval is a percentile bootstrap that resamples
    seeds jointly (``interval: "paired bootstrap"``); with fewer (down to one pair) it is the range
    over seeds of the per-seed increase ``100 (t_i - c_i) / mean(c)`` (``interval: "range"``),
    which claims no coverage probability.
    """
    treatment = np.asarray(treatment, dtype=np.float64)
    control = np.asarray(control, dtype=np.float64)
    if treatment.ndim != 1 or treatment.shape != control.shape or treatment.size == 0:
        raise ValueError(f"paired runs need equal, non-zero counts (runs,), got shapes "
                         f"{treatment.shape} and {control.shape}")
    if not (np.isfinite(treatment).all() and np.isfinite(control).all()):
        raise ValueError("paired runs hold non-finite values")
    if control.mean() == 0:
        raise ValueError("the control's mean is 0: a percentage increase is undefined")

    def statistic(t, c, axis=-1):
        return 100 * (t.mean(axis=axis) - c.mean(axis=axis)) / np.abs(c.mean(axis=axis))

    estimate = float(statistic(treatment, control))
    n = len(treatment)
    if n >= MIN_BOOTSTRAP_RUNS:
        ci = bootstrap((treatment, control), statistic, paired=True, vectorized=True,
                       n_resamples=N_RESAMPLES, confidence_level=confidence,
                       method="percentile", random_state=seed).confidence_interval
        low, high, method = _degenerate(float(ci.low), float(ci.high), estimate,
                                        "paired bootstrap")
    else:
        per_seed = 100 * (treatment - control) / abs(control.mean())
        # the estimate is the per-seed increases' mean, so it lies in their range; min/max
        # keep that true when the two roundings differ in the last bit
        low = min(float(per_seed.min()), estimate)
        high, method = max(float(per_seed.max()), estimate), "range"
    return {"estimate": estimate, "low": low, "high": high, "n_treatment": n, "n_control": n,
            "interval": method, "pairing": "paired"}


def paired_probability_of_improvement(treatment: Any, control: Any) -> float:
    """P(X_i > Y_i) over seeds i, ties counting one half (runs paired by seed)."""
    treatment = np.asarray(treatment, dtype=np.float64)
    control = np.asarray(control, dtype=np.float64)
    if treatment.shape != control.shape or treatment.size == 0:
        raise ValueError("paired runs need equal, non-zero counts")
    return float(np.mean((treatment > control) + 0.5 * (treatment == control)))


NO_PAIRS = {"estimate": None, "low": None, "high": None, "interval": "none", "pairing": "paired",
            "n_treatment": 0, "n_control": 0}
"""The effect fields of a comparison that has no seed measured by both methods."""


def paired_effect(treatment: Any, control: Any) -> dict[str, Any]:
    """The paired effect of two methods' per-seed values (pandas Series indexed by seed; NaN:
    not measured) on the seeds both measured: `paired_percent_increase` with the paired
    probability of improvement and both means, plus ``pairs`` (how many seeds were paired) and
    ``left_out`` (method role -> the seeds only the other role measured). With no shared seed,
    or a control whose mean is 0 (a percentage is then undefined), the estimate and interval
    are None and ``interval`` is ``"none"``: never a number."""
    t, c = treatment.dropna(), control.dropna()
    shared = t.index.intersection(c.index).sort_values()
    left_out = {role: sorted(int(s) for s in other.index.difference(own.index))
                for role, own, other in (("treatment", t, c), ("control", c, t))}
    info = {"pairs": int(len(shared)), "left_out": {k: v for k, v in left_out.items() if v}}
    t, c = t.loc[shared].to_numpy(np.float64), c.loc[shared].to_numpy(np.float64)
    if len(shared) == 0 or c.mean() == 0:
        why = "no seed measured by both" if len(shared) == 0 else "the control's mean is 0"
        return {**NO_PAIRS, "n_treatment": len(shared), "n_control": len(shared), "why": why,
                "treatment_mean": float(t.mean()) if len(t) else None,
                "control_mean": float(c.mean()) if len(c) else None,
                "probability_of_improvement": None, **info}
    return {**paired_percent_increase(t, c), "treatment_mean": float(t.mean()),
            "control_mean": float(c.mean()),
            "probability_of_improvement": paired_probability_of_improvement(t, c), **info}


PERMUTATIONS = 100_000
"""Sign patterns of a Monte Carlo sign-flip test (all 2**n of them when that is no more)."""


def sign_flip_test(differences: Any, resamples: int = PERMUTATIONS, seed: int = 0) -> dict:
    """Two-sided paired permutation test of "the mean per-seed difference is 0": under the null
    each seed's difference is as likely positive as negative, so its sign is flipped at random.
    Exact (every one of the 2**n sign patterns) when 2**n <= `resamples`, else Monte Carlo with
    `resamples` random patterns and p = (1 + hits) / (1 + resamples), which is never 0.
    Returns p, method and n."""
    d = np.asarray(differences, dtype=np.float64)
    if d.ndim != 1 or d.size == 0 or not np.isfinite(d).all():
        raise ValueError(f"differences must be a non-empty finite 1-D array, got shape {d.shape}")
    n = d.size
    observed = abs(np.ones(n) @ d)
    tie = observed * (1 - 1e-12)  # equal sums computed in another order still count as ties
    if n < 63 and 2 ** n <= resamples:
        patterns = (np.arange(2 ** n)[:, None] >> np.arange(n)) & 1
        sums = np.abs((1 - 2 * patterns).astype(np.float64) @ d)
        return {"p": float(np.mean(sums >= tie)), "method": "exact sign-flip", "n": n}
    generator = np.random.default_rng(seed)
    hits = 0
    for start in range(0, resamples, 10_000):
        signs = generator.choice((-1.0, 1.0), size=(min(10_000, resamples - start), n))
        hits += int(np.sum(np.abs(signs @ d) >= tie))
    return {"p": (1 + hits) / (1 + resamples), "method": f"Monte Carlo sign-flip ({resamples})",
            "n": n}


def holm(pvalues: Any) -> np.ndarray:
    """Holm's step-down adjustment of a family of p-values (same order as given): it controls
    the chance of any false rejection in the family at the nominal level."""
    p = np.asarray(pvalues, dtype=np.float64)
    if p.ndim != 1 or np.any((p < 0) | (p > 1)) or not np.isfinite(p).all():
        raise ValueError(f"p-values must be a 1-D array in [0, 1], got {pvalues!r}")
    order = np.argsort(p, kind="stable")
    m = p.size
    adjusted = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * p[order]))
    out = np.empty(m)
    out[order] = adjusted
    return out


def _percent(t: np.ndarray, c: np.ndarray) -> np.ndarray:
    return 100 * (t - c) / np.abs(c)


STATISTICS = {"percent": _percent, "difference": lambda t, c: t - c}
"""How two methods' means become one effect: percent of the control's |mean|, or the plain
difference (percentage points when the values are percentages)."""


def paired_bootstrap(treatment: Any, control: Any, statistic: str = "percent",
                     confidence: float = 0.95, resamples: int = N_RESAMPLES,
                     seed: int = 0) -> dict:
    """`crossed_bootstrap` with one map: seeds resampled jointly for both methods."""
    t, c = (np.asarray(v, dtype=np.float64)[None, :] for v in (treatment, control))
    out = crossed_bootstrap(t, c, statistic, confidence, resamples, seed, maps=False)
    return {**out, "interval": "paired bootstrap"}


def crossed_bootstrap(treatment: Any, control: Any, statistic: str = "percent",
                      confidence: float = 0.95, resamples: int = N_RESAMPLES, seed: int = 0,
                      maps: bool = True) -> dict:
    """An effect of (maps, seeds) values: entry [m, s] was measured under map m (the same map for
    both methods) on the run of seed s (the same seed for both). Estimate: `statistic` of the two
    grand means. Interval: percentile bootstrap that resamples seeds and, with `maps`, maps too,
    each with replacement and independently (maps and seeds are crossed factors), so the
    map-to-map variance is carried into the interval; ``maps=False`` keeps the maps fixed."""
    t, c = (np.asarray(v, dtype=np.float64) for v in (treatment, control))
    if t.ndim != 2 or t.shape != c.shape or t.shape[1] < MIN_BOOTSTRAP_RUNS:
        raise ValueError(f"need equal (maps, seeds) arrays with at least {MIN_BOOTSTRAP_RUNS} "
                         f"seeds, got {t.shape} and {c.shape}")
    if not (np.isfinite(t).all() and np.isfinite(c).all()):
        raise ValueError("crossed_bootstrap got non-finite values")
    effect = STATISTICS[statistic]
    estimate = float(effect(t.mean(), c.mean()))
    if statistic == "percent" and c.mean() == 0:
        raise ValueError("the control's mean is 0: a percentage increase is undefined")
    generator = np.random.default_rng(seed)
    n_maps, n_seeds = t.shape
    m = (generator.integers(0, n_maps, (resamples, n_maps)) if maps
         else np.broadcast_to(np.arange(n_maps), (resamples, n_maps)))
    s = generator.integers(0, n_seeds, (resamples, n_seeds))
    index = (m[:, :, None], s[:, None, :])
    draws = effect(t[index].mean(axis=(1, 2)), c[index].mean(axis=(1, 2)))
    alpha = (1 - confidence) / 2
    low, high = (float(q) for q in np.quantile(draws, [alpha, 1 - alpha]))
    low, high, method = _degenerate(min(low, estimate), max(high, estimate), estimate,
                                    "crossed bootstrap (seeds x maps)" if maps and n_maps > 1
                                    else "paired bootstrap")
    return {"estimate": estimate, "low": low, "high": high, "interval": method,
            "treatment_mean": float(t.mean()), "control_mean": float(c.mean()),
            "n_seeds": n_seeds, "n_maps": n_maps}


MAGNITUDE_VERDICTS = ("consistent with the paper's magnitude", "smaller than the paper's",
                      "larger than the paper's", "opposite sign")
"""Where the paper's value lies relative to our interval (`magnitude_verdict`)."""


def magnitude_verdict(low: float, high: float, paper: float) -> str:
    """Whether our interval [low, high] holds the paper's value: inside, "consistent with the
    paper's magnitude"; entirely on the other side of 0 from it, "opposite sign"; otherwise
    "smaller" or "larger" than the paper's (in the direction of the paper's sign)."""
    if not low <= high:
        raise ValueError(f"an interval needs low <= high, got [{low}, {high}]")
    if low <= paper <= high:
        return MAGNITUDE_VERDICTS[0]
    sign = 1.0 if paper > 0 else -1.0
    lo, hi = sorted((sign * low, sign * high))  # in the paper's direction, the paper is > 0
    if hi < 0:
        return MAGNITUDE_VERDICTS[3]
    return MAGNITUDE_VERDICTS[1] if hi < abs(paper) else MAGNITUDE_VERDICTS[2]


def normalized_score(returns: Any, random: float, solved: float) -> np.ndarray:
    """Returns on a scale where the random policy scores 0 and the env's solved threshold 1, so
    that a difference does not depend on where the env puts its zero (negative-reward tasks)."""
    if solved == random:
        raise ValueError(f"solved ({solved}) and random ({random}) must differ")
    return (np.asarray(returns, dtype=np.float64) - random) / (solved - random)


def minimum_detectable_effect(sd_difference: float, n: int, alpha: float,
                              power: float = 0.8) -> float:
    """The smallest true mean of paired differences that a two-sided test at level `alpha`
    detects with probability `power` from `n` pairs whose differences have sd `sd_difference`
    (the t approximation: ``(t[1 - alpha/2] + t[power]) * sd / sqrt(n)``, n - 1 df)."""
    from scipy.stats import t as student

    if n < 2 or not 0 < alpha < 1 or not 0 < power < 1 or not sd_difference >= 0:
        raise ValueError(f"need n >= 2, 0 < alpha, power < 1 and sd >= 0, got n={n}, "
                         f"alpha={alpha}, power={power}, sd={sd_difference}")
    df = n - 1
    return float((student.ppf(1 - alpha / 2, df) + student.ppf(power, df))
                 * sd_difference / np.sqrt(n))


def equivalence(treatment: Any, control: Any, margin: float, alpha: float, tests: int = 1,
                resamples: int = N_RESAMPLES, seed: int = 0) -> dict:
    """Two one-sided tests of "the paired percent increase lies within (-margin, +margin)", by
    interval inclusion: the (1 - 2 alpha / tests) paired bootstrap interval (each one-sided test
    at alpha / tests, Bonferroni over `tests` equivalence tests) must lie inside the margins."""
    if not margin > 0 or tests < 1:
        raise ValueError(f"need margin > 0 and tests >= 1, got margin={margin}, tests={tests}")
    confidence = 1 - 2 * alpha / tests
    r = paired_bootstrap(treatment, control, "percent", confidence, resamples, seed)
    return {"estimate": r["estimate"], "low": r["low"], "high": r["high"],
            "confidence": confidence, "margin": float(margin),
            "equivalent": bool(-margin < r["low"] and r["high"] < margin)}


def iqm(scores: Any) -> float:
    """The interquartile mean of runs' scores (runs,): the mean of the middle 50 %, as rliable's
    ``metrics.aggregate_iqm`` (scipy's ``trim_mean(scores, 0.25)``)."""
    from scipy.stats import trim_mean

    return float(trim_mean(_check_runs(scores, "scores", 1), 0.25))


def iqm_interval(scores: Any, confidence: float = 0.95, resamples: int = N_RESAMPLES,
                 seed: int = 0) -> dict:
    """`iqm` with a percentile bootstrap over runs (rliable's stratified bootstrap for one task:
    runs resampled with replacement)."""
    scores = _check_runs(scores, "scores", 1)
    if len(scores) < MIN_BOOTSTRAP_RUNS:
        raise ValueError(f"need at least {MIN_BOOTSTRAP_RUNS} runs, got {len(scores)}")
    from scipy.stats import trim_mean

    draws = np.random.default_rng(seed).integers(0, len(scores), (resamples, len(scores)))
    values = trim_mean(scores[draws], 0.25, axis=1)
    alpha = (1 - confidence) / 2
    low, high = np.quantile(values, [alpha, 1 - alpha])
    return {"estimate": iqm(scores), "low": float(low), "high": float(high)}


def performance_profile(scores: Any, thresholds: Any) -> np.ndarray:
    """The fraction of runs whose score exceeds each threshold (rliable's run-score profile)."""
    scores = np.asarray(scores, dtype=np.float64)
    return (scores[:, None] > np.asarray(thresholds, dtype=np.float64)[None, :]).mean(axis=0)


def _effect_and_se(t: np.ndarray, c: np.ndarray, statistic: str) -> tuple:
    """The effect of paired runs (..., n) and its standard error: for the percent increase the
    delta method's, from the linearized per-seed values ``(t_i - R c_i) / |mean(c)|`` with
    ``R = mean(t) / mean(c)``; for the difference, the paired differences' sd / sqrt(n)."""
    n, mt, mc = t.shape[-1], t.mean(axis=-1), c.mean(axis=-1)
    if statistic == "percent":
        linear = (t - (mt / mc)[..., None] * c) / np.abs(mc)[..., None]
        return 100 * (mt - mc) / np.abs(mc), 100 * linear.std(axis=-1, ddof=1) / np.sqrt(n)
    return mt - mc, (t - c).std(axis=-1, ddof=1) / np.sqrt(n)


def studentized_bootstrap(treatment: Any, control: Any, statistic: str = "percent",
                          confidence: float = 0.95, resamples: int = N_RESAMPLES,
                          seed: int = 0) -> dict:
    """`paired_bootstrap`'s effect with a studentized (bootstrap-t) interval: seeds resampled
    jointly, each resample's effect divided by its own standard error (`_effect_and_se`), the
    interval the estimate minus the quantiles of that pivot times the standard error. At 20
    seeds a plain percentile interval of a ratio of means under-covers on skewed data, and so
    does BCa; this one held its level best in ``benchmarks/intervals.py``'s simulation."""
    t, c = (np.asarray(v, dtype=np.float64) for v in (treatment, control))
    if t.ndim != 1 or t.shape != c.shape or len(t) < MIN_BOOTSTRAP_RUNS:
        raise ValueError(f"need equal (seeds,) arrays with at least {MIN_BOOTSTRAP_RUNS} seeds, "
                         f"got {t.shape} and {c.shape}")
    if not (np.isfinite(t).all() and np.isfinite(c).all()):
        raise ValueError("studentized_bootstrap got non-finite values")
    if statistic == "percent" and c.mean() == 0:
        raise ValueError("the control's mean is 0: a percentage increase is undefined")
    estimate, se = (float(v) for v in _effect_and_se(t, c, statistic))
    if se == 0:
        low, high, method = estimate, estimate, "degenerate"
    else:
        draws = np.random.default_rng(seed).integers(0, len(t), (resamples, len(t)))
        effects, errors = _effect_and_se(t[draws], c[draws], statistic)
        pivots = (effects - estimate)[errors > 0] / errors[errors > 0]
        alpha = (1 - confidence) / 2
        q_low, q_high = np.quantile(pivots, [alpha, 1 - alpha])
        low, high, method = _degenerate(estimate - q_high * se, estimate - q_low * se, estimate,
                                        "paired studentized bootstrap")
    return {"estimate": estimate, "low": low, "high": high, "interval": method,
            "treatment_mean": float(t.mean()), "control_mean": float(c.mean()),
            "n_seeds": len(t), "n_maps": 1}


def non_inferiority(treatment: Any, control: Any, margin: float, alpha: float, tests: int = 1,
                    resamples: int = N_RESAMPLES, seed: int = 0) -> dict:
    """The one-sided test of "the paired percent increase is above -`margin`" by interval
    inclusion: the lower end of the (1 - 2 alpha / tests) paired studentized interval (a
    one-sided level alpha / tests, Bonferroni over `tests` tests) must lie above -margin."""
    if not margin > 0 or tests < 1:
        raise ValueError(f"need margin > 0 and tests >= 1, got margin={margin}, tests={tests}")
    confidence = 1 - 2 * alpha / tests
    r = studentized_bootstrap(treatment, control, "percent", confidence, resamples, seed)
    return {"estimate": r["estimate"], "low": r["low"], "high": r["high"],
            "confidence": confidence, "margin": float(margin),
            "shown": bool(r["low"] > -margin)}


def probability_of_improvement_interval(treatment: Any, control: Any, confidence: float = 0.95,
                                        resamples: int = N_RESAMPLES, seed: int = 0) -> dict:
    """`probability_of_improvement` with rliable's interval: a percentile bootstrap that
    resamples each method's runs independently (a stratified bootstrap)."""
    t = _check_runs(treatment, "treatment", 1)
    c = _check_runs(control, "control", 1)
    if min(len(t), len(c)) < MIN_BOOTSTRAP_RUNS:
        raise ValueError(f"need at least {MIN_BOOTSTRAP_RUNS} runs per method")
    generator = np.random.default_rng(seed)
    draws = np.empty(resamples)
    for i in range(resamples):
        x = t[generator.integers(0, len(t), len(t))][:, None]
        y = c[generator.integers(0, len(c), len(c))][None, :]
        draws[i] = np.mean((x > y) + 0.5 * (x == y))
    alpha = (1 - confidence) / 2
    low, high = np.quantile(draws, [alpha, 1 - alpha])
    return {"estimate": probability_of_improvement(t, c), "low": float(low), "high": float(high)}


def non_inferiority_power(sd_difference: float, margin: float, n: int, alpha: float) -> float:
    """The probability that a one-sided test at level `alpha` shows "the mean paired difference
    is above -`margin`" from `n` pairs when the true difference is 0 (t approximation; `margin`
    and `sd_difference` in the same unit)."""
    from scipy.stats import t as student

    if n < 2 or not 0 < alpha < 1 or not margin > 0 or not sd_difference >= 0:
        raise ValueError(f"need n >= 2, 0 < alpha < 1, margin > 0 and sd >= 0, got n={n}, "
                         f"alpha={alpha}, margin={margin}, sd={sd_difference}")
    if sd_difference == 0:
        return 1.0
    df = n - 1
    shift = margin / (sd_difference / np.sqrt(n))
    return float(student.cdf(shift - student.ppf(1 - alpha, df), df))


def seeds_for_effect(sd_difference: float, effect: float, alpha: float, power: float = 0.8,
                     most: int = 100_000) -> int:
    """The fewest seeds whose `minimum_detectable_effect` is at most `effect`."""
    if not effect > 0:
        raise ValueError(f"effect must be positive, got {effect}")
    n = 2
    while minimum_detectable_effect(sd_difference, n, alpha, power) > effect:
        n = n * 2 if n < 64 else n + max(1, n // 8)
        if n > most:
            return most
    low = max(2, n // 2)
    while low < n:  # the smallest n in (n // 2, n] that detects it
        middle = (low + n) // 2
        if minimum_detectable_effect(sd_difference, middle, alpha, power) <= effect:
            n = middle
        else:
            low = middle + 1
    return n
