"""Statistics over runs, as pure functions of ``(runs, ...)`` arrays (rliable style)."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.stats import bootstrap

__all__ = ["mean_band", "percent_increase", "probability_of_improvement",
           "paired_percent_increase", "paired_probability_of_improvement", "MIN_BOOTSTRAP_RUNS"]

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
    if not (np.isfinite(low) and np.isfinite(high)):  # degenerate resamples (e.g. equal runs)
        low = high = estimate
    return {"estimate": estimate, "low": low, "high": high,
            "n_treatment": int(len(treatment)), "n_control": int(len(control)),
            "interval": "bootstrap", "pairing": "unpaired"}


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
    seeds jointly (``interval: "paired bootstrap"``); with fewer it is the range over seeds of the
    per-seed increase ``100 (t_i - c_i) / mean(c)`` (``interval: "range"``), which claims no
    coverage probability.
    """
    treatment = _check_runs(treatment, "treatment", 1)
    control = _check_runs(control, "control", 1)
    if treatment.shape != control.shape:
        raise ValueError(f"paired runs need equal counts, got {len(treatment)} and {len(control)}")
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
        low, high, method = float(ci.low), float(ci.high), "paired bootstrap"
        if not (np.isfinite(low) and np.isfinite(high)):
            low = high = estimate
    else:
        per_seed = 100 * (treatment - control) / abs(control.mean())
        low, high, method = float(per_seed.min()), float(per_seed.max()), "range"
    return {"estimate": estimate, "low": low, "high": high, "n_treatment": n, "n_control": n,
            "interval": method, "pairing": "paired"}


def paired_probability_of_improvement(treatment: Any, control: Any) -> float:
    """P(X_i > Y_i) over seeds i, ties counting one half (runs paired by seed)."""
    treatment = np.asarray(treatment, dtype=np.float64)
    control = np.asarray(control, dtype=np.float64)
    if treatment.shape != control.shape or treatment.size == 0:
        raise ValueError("paired runs need equal, non-zero counts")
    return float(np.mean((treatment > control) + 0.5 * (treatment == control)))
