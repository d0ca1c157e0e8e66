"""Statistics over runs, as pure functions of ``(runs, ...)`` arrays (rliable style)."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.stats import bootstrap

__all__ = ["mean_band", "percent_increase", "probability_of_improvement",
           "paired_percent_increase", "paired_probability_of_improvement", "paired_effect",
           "MIN_BOOTSTRAP_RUNS"]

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
        low, high, method = float(ci.low), float(ci.high), "paired bootstrap"
        if not (np.isfinite(low) and np.isfinite(high)):
            low = high = estimate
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
