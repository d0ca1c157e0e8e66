"""How well a learner learned: per-seed summaries of the training and greedy curves, and their
paired effects between start methods.

Questions each number answers:

* ``reward`` -- the paper's definition: mean training return of a run's last 100 episodes (its
  own starts, its own exploration noise);
* ``greedy_final`` -- how good is the final network on the task as posed? Mean greedy return of
  the last snapshot from the env's default starts (`replication.envs.greedy`);
* ``auc_train`` / ``auc_greedy`` -- how good over the whole run, wherever a collapse falls? The
  normalized area under the training-return curve (mean return over all episodes) and under the
  greedy curve (trapezoid over the snapshots' training episodes -- or env steps, ``axis="steps"``,
  for step-cadence runs -- divided by their span);
* ``episodes_to`` / ``steps_to`` -- how fast? The first episode (and the env steps then) at which
  the mean training return of the last `window` episodes reaches `threshold` (CartPole-v1's
  "solved" 475); NaN when never.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from replication.analysis.stats import paired_effect

__all__ = ["SOLVED", "METRICS", "GREEDY_AXES", "seed_metrics", "greedy_curve",
           "learning_effects", "solved_table", "learned_by_learner", "score_effects",
           "learned_table"]

SOLVED = 475.0
"""CartPole-v1's reward threshold (``gymnasium.envs.registry["CartPole-v1"].reward_threshold``)."""

METRICS = ("reward", "greedy_final", "auc_train", "auc_greedy")
"""The per-seed metrics compared between methods (see the module docstring)."""


def _first_reach(returns: np.ndarray, steps: np.ndarray, threshold: float,
                 window: int) -> tuple[float, float]:
    if len(returns) < window:
        return np.nan, np.nan
    means = np.convolve(returns, np.ones(window) / window, mode="valid")
    hit = np.flatnonzero(means >= threshold)
    if not len(hit):
        return np.nan, np.nan
    j = hit[0] + window - 1  # the episode (0-based) that completes the window
    return float(j + 1), float(steps[j])


GREEDY_AXES = ("episode", "steps")
"""What the greedy curve runs over: training episodes (episode cadence) or env steps (step
cadence, `TrainConfig.eval_every_steps`, where methods' episode counts differ)."""


def _check_axis(axis: str) -> str:
    if axis not in GREEDY_AXES:
        raise ValueError(f"axis must be one of {GREEDY_AXES}, got {axis!r}")
    return axis


def seed_metrics(episodes: pd.DataFrame, greedy: pd.DataFrame | None, *, last: int = 100,
                 threshold: float = SOLVED, window: int = 100,
                 axis: str = "episode") -> pd.DataFrame:
    """One row per seed: `METRICS` plus episodes_to, steps_to, episodes (finished) and steps
    (at the last finished episode). `greedy` None: the greedy columns are NaN; `axis`: what the
    greedy AUC integrates over (`GREEDY_AXES`)."""
    _check_axis(axis)
    rows = []
    for seed, run in episodes.sort_values(["seed", "episode"]).groupby("seed", sort=True):
        returns, steps = run["return"].to_numpy(), run["steps"].to_numpy()
        to_ep, to_steps = _first_reach(returns, steps, threshold, window)
        row = {"seed": int(seed), "reward": float(returns[-last:].mean()),
               "auc_train": float(returns.mean()), "episodes_to": to_ep, "steps_to": to_steps,
               "episodes": len(returns), "steps": int(steps[-1])}
        row.update(_greedy_metrics(greedy, int(seed), axis))
        rows.append(row)
    return pd.DataFrame(rows)


def _greedy_metrics(greedy: pd.DataFrame | None, seed: int, axis: str) -> dict[str, float]:
    if greedy is None:
        return {"greedy_final": np.nan, "auc_greedy": np.nan}
    curve = greedy[greedy["seed"] == seed].groupby(axis)["return"].mean()
    if curve.empty:
        raise ValueError(f"no greedy evaluation of seed {seed}")
    x, y = curve.index.to_numpy(np.float64), curve.to_numpy()
    auc = float(y[0]) if len(x) == 1 else float(np.trapezoid(y, x) / (x[-1] - x[0]))
    return {"greedy_final": float(y[-1]), "auc_greedy": auc}


def greedy_curve(greedy: pd.DataFrame, axis: str = "episode") -> tuple[np.ndarray, np.ndarray]:
    """(training episodes or env steps (T,), mean greedy return (runs, T)) on the snapshots every
    run has (`axis`: `GREEDY_AXES`)."""
    wide = greedy.groupby(["seed", _check_axis(axis)])["return"].mean().unstack(axis)
    wide = wide.dropna(axis=1)
    return wide.columns.to_numpy(), wide.to_numpy()


def learning_effects(metrics: dict[str, pd.DataFrame], comparisons: tuple,
                     names: tuple[str, ...] = METRICS) -> list[dict[str, Any]]:
    """For each (treatment, control) of `comparisons` present in `metrics` (method ->
    `seed_metrics` frame) and each metric: the paired percent increase of the means
    (a paired bootstrap from 10 seeds, the range below) and the paired probability of
    improvement, on the seeds both methods measured
    (`replication.analysis.stats.paired_effect`); a metric neither measured is left out."""
    rows = []
    for method, control in comparisons:
        if method not in metrics or control not in metrics:
            continue
        t_frame, c_frame = metrics[method].set_index("seed"), metrics[control].set_index("seed")
        for name in names:
            t, c = t_frame[name].replace([np.inf, -np.inf], np.nan), c_frame[name].replace(
                [np.inf, -np.inf], np.nan)
            if t.isna().all() and c.isna().all():
                continue  # not measured for these runs (e.g. no greedy evaluation)
            rows.append({"method": method, "control": control, "metric": name,
                         **paired_effect(t, c)})
    return rows


def solved_table(metrics: dict[str, pd.DataFrame]) -> list[dict[str, Any]]:
    """Per method: how many runs reached the threshold, and the median episodes and env steps
    until they did, counting a run that never did as its whole budget (so the median is a lower
    bound when fewer than half reached it)."""
    rows = []
    for method, m in metrics.items():
        reached = np.isfinite(m["episodes_to"].to_numpy())
        episodes = np.where(reached, m["episodes_to"], m["episodes"])
        steps = np.where(reached, m["steps_to"], m["steps"])
        rows.append({"method": method, "runs": len(m), "reached": int(reached.sum()),
                     "median episodes to reach": float(np.median(episodes)),
                     "median env steps to reach": float(np.median(steps)),
                     "median is a lower bound": bool(reached.sum() <= len(m) / 2)})
    return rows


def learned_by_learner(metrics: dict[str, dict[str, pd.DataFrame]],
                       random_returns: Any) -> dict[str, bool]:
    """learner -> whether it learned the task under at least one method (`learned_table`: the
    95 % interval of the final greedy return above the random policy's mean). A learner that
    learns under none says nothing about start methods, so `claim_summary` reports it apart."""
    return {label: any(r["learned"] for r in learned_table(by_method, random_returns))
            for label, by_method in metrics.items()}


def learned_table(metrics: dict[str, pd.DataFrame], random_returns: Any) -> list[dict[str, Any]]:
    """Did each method's learner learn the task at its budget? Per method: the mean final greedy
    return over runs with a 95 % percentile-bootstrap interval over runs, beside the random
    policy's mean return; ``learned`` when the interval lies above it."""
    from replication.analysis.stats import mean_band

    floor = float(np.mean(random_returns))
    rows = []
    for method, m in metrics.items():
        band = mean_band(m["greedy_final"].to_numpy()[:, None])
        low, high = float(band["low"][0]), float(band["high"][0])
        rows.append({"method": method, "runs": len(m), "final greedy return": float(band["mean"][0]),
                     "95 % CI low": low, "95 % CI high": high, "random policy": floor,
                     "learned": bool(low > floor)})
    return rows


SCORED = ("reward", "greedy_final")
"""The metrics `score_effects` compares as normalized scores."""


def _difference(t: np.ndarray, c: np.ndarray) -> dict[str, Any]:
    from replication.analysis.stats import MIN_BOOTSTRAP_RUNS, paired_bootstrap

    if len(t) >= MIN_BOOTSTRAP_RUNS:
        return paired_bootstrap(t, c, "difference")
    d = t - c
    return {"estimate": float(d.mean()), "low": float(min(d.min(), d.mean())),
            "high": float(max(d.max(), d.mean())), "interval": "range"}


def score_effects(metrics: dict[str, pd.DataFrame], comparisons: tuple, random: float,
                  solved: float, names: tuple[str, ...] = SCORED) -> list[dict[str, Any]]:
    """Paired differences of `names` between methods, raw (in return) and as normalized scores
    (`replication.analysis.stats.normalized_score`: the random policy 0, the env's solved
    threshold 1). For tasks whose rewards are negative a percent of the control's mean says
    where the env puts its zero; these two do not. Paired percentile bootstrap from 10 seeds,
    the seeds' range below."""
    from replication.analysis.stats import normalized_score

    rows = []
    for method, control in comparisons:
        if method not in metrics or control not in metrics:
            continue
        t, c = metrics[method].set_index("seed"), metrics[control].set_index("seed")
        shared = t.index.intersection(c.index).sort_values()
        for name in names:
            x, y = (f.loc[shared, name].to_numpy(np.float64) for f in (t, c))
            raw = _difference(x, y)
            score = _difference(normalized_score(x, random, solved), normalized_score(y, random, solved))
            rows.append({"method": method, "control": control, "metric": name,
                         "runs": len(shared), "raw": raw, "score": score})
    return rows


