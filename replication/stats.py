"""Statistics over runs, as pure functions of ``(runs, ...)`` arrays (rliable style)."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.stats import bootstrap

__all__ = ["mean_band", "percent_increase", "probability_of_improvement"]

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
    """100 * (mean(treatment) - mean(control)) / mean(control) over independent runs (runs,),
    with a bootstrap interval resampling both groups."""
    treatment = _check_runs(treatment, "treatment", 1)
    control = _check_runs(control, "control", 1)
    if control.mean() == 0:
        raise ValueError("the control's mean is 0: a percentage increase is undefined")

    def statistic(t, c, axis=-1):
        return 100 * (t.mean(axis=axis) - c.mean(axis=axis)) / c.mean(axis=axis)

    ci = bootstrap((treatment, control), statistic, vectorized=True, n_resamples=N_RESAMPLES,
                   confidence_level=confidence, method="percentile", random_state=seed)
    estimate = float(statistic(treatment, control))
    low, high = float(ci.confidence_interval.low), float(ci.confidence_interval.high)
    if not (np.isfinite(low) and np.isfinite(high)):  # degenerate resamples (e.g. equal runs)
        low = high = estimate
    return {"estimate": estimate, "low": low, "high": high,
            "n_treatment": int(len(treatment)), "n_control": int(len(control))}


def probability_of_improvement(treatment: Any, control: Any) -> float:
    """P(X > Y) for X a treatment run and Y a control run, ties counting one half: the share of
    run pairs in which the treatment beats the control."""
    treatment = np.asarray(treatment, dtype=np.float64)[:, None]
    control = np.asarray(control, dtype=np.float64)[None, :]
    if treatment.size == 0 or control.size == 0:
        raise ValueError("probability_of_improvement needs runs in both groups")
    return float(np.mean((treatment > control) + 0.5 * (treatment == control)))
