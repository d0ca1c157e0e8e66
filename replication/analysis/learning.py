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

from replication.analysis.report import (headline_verdict, interval_cell, judgement, number_cell,
                                        too_few)
from replication.analysis.stats import paired_effect

__all__ = ["SOLVED", "METRICS", "GREEDY_AXES", "METRIC_NAMES", "seed_metrics", "greedy_curve",
           "learning_effects", "solved_table", "learned_by_learner", "score_effects", "score_markdown", "effect_verdict", "effects_markdown", "task_verdicts",
           "claim_summary", "solved_markdown", "learned_table"]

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


METRIC_NAMES = {"reward": "reward per episode (last 100 training episodes)",
                "greedy_final": "final greedy return", "auc_train": "AUC of training return",
                "auc_greedy": "AUC of greedy return"}
"""How each metric is named in tables and verdicts."""


def effect_verdict(r: dict) -> str:
    """One sentence for an effect row, carried by its interval."""
    what = f"{r['learner']}: {r['method']} vs {r['control']}, {METRIC_NAMES[r['metric']]}"
    said = judgement(r)
    if said == "too few runs":
        return too_few(what, r)
    return f"{what}: {said}, {interval_cell(r)}."


def effects_markdown(rows: list[dict], note: str) -> str:
    """A markdown table of `learning_effects` rows (each with ``learner``), the interval method
    under it, then a verdict per coverage-vs-baseline row."""
    header = ["learner", "comparison", "metric", "increase [95 % CI]", "P(improvement)",
              "means (method / control)", "runs"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        lines.append("| " + " | ".join([
            r["learner"], f"{r['method']} vs {r['control']}", METRIC_NAMES[r["metric"]], interval_cell(r),
            number_cell(r["probability_of_improvement"], "{:.2f}"),
            f"{number_cell(r['treatment_mean'], '{:.4g}')} / "
            f"{number_cell(r['control_mean'], '{:.4g}')}", str(r["n_treatment"])]) + " |")
    method = ("Intervals: paired percentile bootstrap over seeds (5000 resamples; every method of "
              "a learner trains the same seeds); † fewer than 10 runs: the range over seeds of the "
              "per-seed increase, not a confidence interval. P(improvement): share of seeds whose "
              "run beats the control's run of the same seed.")
    sentences = [f"- {effect_verdict(r)}" for r in rows
                 if (r["method"], r["control"]) == ("coverage", "baseline")]
    return ("\n".join(lines) + "\n\n" + note + " " + method + "\n\n**Verdicts, coverage vs "
            "baseline** (written by code from the intervals above):\n\n" + "\n".join(sentences)
            + "\n")


def learned_by_learner(metrics: dict[str, dict[str, pd.DataFrame]],
                       random_returns: Any) -> dict[str, bool]:
    """learner -> whether it learned the task under at least one method (`learned_table`: the
    95 % interval of the final greedy return above the random policy's mean). A learner that
    learns under none says nothing about start methods, so `claim_summary` reports it apart."""
    return {label: any(r["learned"] for r in learned_table(by_method, random_returns))
            for label, by_method in metrics.items()}


def claim_summary(rows: list[dict], learned: dict[str, bool] | None = None) -> str:
    """Under which learners the paper's claim (coverage raises the reward per episode over the
    baseline) holds, by its interval, for the paper's reward and the final greedy return.
    Learners that `learned` marks False are listed apart and not counted as evidence."""
    learned = learned or {}
    apart = sorted({r["learner"] for r in rows if learned.get(r["learner"]) is False})
    rows = [r for r in rows if r["learner"] not in apart]
    lines = []
    for metric in ("reward", "greedy_final"):
        part = [r for r in rows if (r["method"], r["control"], r["metric"])
                == ("coverage", "baseline", metric)]
        groups: dict[str, list[str]] = {}
        for r in part:
            groups.setdefault(judgement(r), []).append(f"{r['learner']} ({interval_cell(r)})")
        said = "; ".join(f"**{k}** under {', '.join(v)}" for k, v in groups.items() if v)
        lines.append(f"- Coverage vs baseline, {METRIC_NAMES[metric]}: {said}.")
    if apart:
        lines.append(f"- Not counted: {', '.join(apart)}, which did not learn under any method "
                     "(no method's final greedy return has a 95 % interval above the random "
                     "policy's mean return).")
    judged = [r for r in rows if (r["method"], r["control"], r["metric"]) ==
              ("coverage", "baseline", "reward") and judgement(r) in (
                  "higher", "lower", "no difference established")]
    holds = [r["learner"] for r in judged if r["low"] > 0]
    head = ("Too few runs per learner for a verdict on the paper's reward claim." if not judged else
            f"The paper's reward claim holds (a paired 95 % interval above zero) under: "
            f"{', '.join(holds)}." if holds else
            "The paper's reward claim holds under none of these learners: no paired 95 % interval "
            "of coverage vs baseline lies above zero.")
    return head + "\n\n" + "\n".join(lines) + "\n"


def solved_markdown(rows: list[dict]) -> str:
    """`solved_table` rows (each with ``learner``) as a markdown table."""
    lines = ["| learner | method | reached / runs | median episodes | median env steps |",
             "|---|---|---|---|---|"]
    for r in rows:
        bound = " (lower bound)" if r["median is a lower bound"] else ""
        lines.append(f"| {r['learner']} | {r['method']} | {r['reached']} / {r['runs']} | "
                     f"{r['median episodes to reach']:.0f}{bound} | "
                     f"{r['median env steps to reach']:.0f}{bound} |")
    return "\n".join(lines) + ("\n\nThe threshold: a 100-episode mean training return of "
                               f"{SOLVED:.0f} (CartPole-v1's reward threshold); a run that never "
                               "reached it counts as its whole budget.\n")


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


def task_verdicts(task: str, tables: dict[str, list[dict]], greedy_rows: list[dict],
                  scores: list[dict] = ()) -> str:
    """The verdicts of one task: APC and reward rows of `tables` (`reference_tables` output) and
    the final-greedy rows of `replication.analysis.learning.learning_effects` and the normalized
    scores of `score_effects`, for every comparison involving coverage, each carried by its
    interval."""
    lines = [f"**{task}**", ""]
    for label, rows in tables.items():
        for r in rows:
            if "coverage" in (r["method"], r["control"]) and (r["metric"] == "apc" or
                                                               label == next(iter(tables))):
                lines.append(f"- {headline_verdict({**r, 'mode': label})}")
    lines += [f"- {effect_verdict({**r, 'learner': task})}" for r in greedy_rows
              if "coverage" in (r["method"], r["control"])]
    lines += [f"- {score_verdict(r)}" for r in scores if "coverage" in (r["method"], r["control"])]
    return "\n".join(lines) + "\n"


def score_verdict(r: dict) -> str:
    """One sentence for a `score_effects` row, carried by the normalized score's interval."""
    s = r["score"]
    said = judgement({**s, "n_treatment": r["runs"]})
    return (f"{r['method']} vs {r['control']}, {METRIC_NAMES[r['metric']]} (normalized score): "
            f"{said}, {s['estimate']:+.3f} [{s['low']:+.3f}, {s['high']:+.3f}]"
            + (" (a range: too few runs for an interval)." if s["interval"] == "range" else "."))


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


def score_markdown(rows: list[dict[str, Any]], random: float, solved: float) -> str:
    """`score_effects` rows as a markdown table with how they were computed."""
    cell = lambda r, fmt: (f"{r['estimate']:{fmt}} [{r['low']:{fmt}}, {r['high']:{fmt}}]"  # noqa: E731
                           + (" †" if r["interval"] == "range" else ""))
    lines = ["| comparison | metric | difference in return [95 % CI] | difference in normalized "
             "score [95 % CI] | runs |", "|---|---|---|---|---|"]
    lines += [f"| {r['method']} vs {r['control']} | {METRIC_NAMES[r['metric']]} | "
              f"{cell(r['raw'], '+.1f')} | {cell(r['score'], '+.3f')} | {r['runs']} |"
              for r in rows]
    return ("\n".join(lines) + f"\n\nNormalized score: (return - {random:.1f}) / "
            f"({solved:.1f} - {random:.1f}), the random policy's mean return 0 and the env's "
            "solved threshold 1. Intervals: paired percentile bootstrap over seeds; † fewer than "
            "10 runs: the range of the per-seed differences.\n")
