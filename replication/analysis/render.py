"""The exploratory tables and sentences, written from their rows: the headline comparisons
(`replication.analysis.report`), the learners' and tasks' effects
(`replication.analysis.learning`). Each function turns rows into markdown or plain sentences, so
a verdict's wording has one owner and can be checked against the numbers it quotes; the
confirmatory studies' tables are `replication.studies.render`'s.
"""

from __future__ import annotations

from typing import Any

from replication.analysis.learning import SOLVED
from replication.analysis.stats import MIN_BOOTSTRAP_RUNS

__all__ = ["interval_cell", "judgement", "too_few", "pairs_note", "headline_verdict",
           "number_cell", "headline_markdown", "markdown_table", "OUTSIDE_LIMIT", "LEFT_OUT_WHY",
           "METRIC_NAMES", "effect_verdict", "effects_markdown", "learners_summary",
           "solved_markdown", "task_verdicts", "score_verdict", "score_markdown"]


# -------------------------------------------------------------- headlines (notebooks 01, 02, 04)


LEFT_OUT_WHY = {"apc": "APC undefined: no batch large enough to embed",
                "reward": "no training episodes"}
"""Why a seed can lack a metric in `final_values` (named in the rows' notes)."""


OUTSIDE_LIMIT = 0.5
"""A reference-mode APC comparison is called not interpretable when most (more than this share)
of a compared method's stored states lie outside the reference cloud
(`ReferenceMap.outside_share`): most of its APC then measures where median placement put states
the map does not contain."""


def interval_cell(r: dict) -> str:
    """An effect row as ``+x.x % [low, high]``, † when the bracket is a range (too few runs),
    or why there is no number."""
    if r.get("interval") == "none":
        return f"no number ({r.get('why', 'no paired runs')})"
    mark = " †" if r.get("interval") == "range" else ""
    return f"{r['estimate']:+.1f} % [{r['low']:+.1f}, {r['high']:+.1f}]{mark}"


def judgement(r: dict) -> str:
    """What an effect row's interval says: ``too few runs`` (a range or no number), ``no
    interval`` (a degenerate one: a zero width is no evidence of a difference), ``higher`` / ``lower`` (the interval excludes 0) or ``no difference established``."""
    if r.get("interval") in ("range", "none"):
        return "too few runs"
    if r.get("interval") == "degenerate":
        return "no interval (every resample gave the same value)"
    return "higher" if r["low"] > 0 else "lower" if r["high"] < 0 else "no difference established"


def paired_runs(n: int) -> str:
    return f"{n} paired run" + ("" if n == 1 else "s")


def too_few(what: str, r: dict) -> str:
    """The sentence of a row whose runs are too few for an interval (`judgement`)."""
    number = "no number" if r.get("interval") == "none" else f"{r['estimate']:+.1f} %"
    return (f"{what}: {number} from {paired_runs(r['n_treatment'])}, too few for an interval; "
            f"no verdict.{pairs_note(r)}")


def pairs_note(r: dict) -> str:
    """`` (n pairs; seeds ... left out: ...)`` when a comparison could not pair every seed."""
    if not r.get("left_out"):
        return ""
    seeds = ", ".join(f"{r['method'] if role == 'treatment' else r['control']} lacks "
                      f"{', '.join(map(str, s))}" for role, s in r["left_out"].items())
    why = LEFT_OUT_WHY.get(r["metric"], "not measured")
    return f" (seeds left out, {why}: {seeds})"


def headline_verdict(r: dict) -> str:
    """One sentence for a headline row, carried by its interval (never by the estimate alone)."""
    what = (f"{r['method']} vs {r.get('control', 'baseline')}, "
            + ("APC" if r["metric"] == "apc" else "reward per episode")
            + (f" ({r['mode']})" if r["metric"] == "apc" and "mode" in r else ""))
    said = judgement(r)
    if said == "too few runs":
        return too_few(what, r)
    if r.get("outside", 0.0) > OUTSIDE_LIMIT:
        return (f"{what}: not interpretable, {interval_cell(r)}: {100 * r['outside']:.0f} % of a "
                "compared method's stored states lie outside this reference map, and median "
                "placement puts them beside their nearest reference states instead.")
    if said.startswith("no interval"):
        return f"{what}: {said}, {interval_cell(r)}.{pairs_note(r)}"
    bracket = "includes" if said == "no difference established" else "excludes"
    return f"{what}: {said}, {interval_cell(r)} (the interval {bracket} 0).{pairs_note(r)}"


def number_cell(value: float | None, fmt: str) -> str:
    """`value` through `fmt`, or a dash for a number that does not exist."""
    return "—" if value is None else fmt.format(value)


def headline_markdown(tables: dict[str, list[dict[str, Any]]], note: str,
                      paper: dict[str, float] | None = None) -> str:
    """A markdown table of `headline` rows per embedding mode, the intervals' method stated under
    it, then one generated verdict per row; a column with the paper's numbers (coverage vs
    baseline) only when `paper` is given."""
    header = ["comparison", "metric", "APC mode (map)", "ours: increase [95 % CI]", "P(improvement)",
              "means (method / control)", "runs"] + (["paper"] if paper else [])
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    sentences, few = [], False
    for position, (mode, rows) in enumerate(tables.items()):
        for r in rows:
            if r["metric"] == "reward" and position > 0:
                continue  # the reward does not depend on the APC mode: listed once
            few |= r.get("interval") in ("range", "none")
            control = r.get("control", "baseline")
            cells = [f"{r['method']} vs {control}",
                     "APC" if r["metric"] == "apc" else "reward per episode",
                     mode if r["metric"] == "apc" else "—", interval_cell(r),
                     number_cell(r["probability_of_improvement"], "{:.2f}"),
                     f"{number_cell(r['treatment_mean'], '{:.4g}')} / "
                     f"{number_cell(r['control_mean'], '{:.4g}')}",
                     f"{r['n_treatment']} / {r['n_control']}"]
            if paper:
                cells.append(f"+{paper[r['metric']]:.1f} %"
                             if (r["method"], control) == ("coverage", "baseline") else "—")
            lines.append("| " + " | ".join(cells) + " |")
            sentences.append("- " + headline_verdict({**r, "mode": mode}))
    method = ("Intervals: paired percentile bootstrap over seeds (runs share seeds across "
              f"methods; 5000 resamples) where a method has at least {MIN_BOOTSTRAP_RUNS} runs; "
              "P(improvement): share of seeds whose run beats the control's run of the same seed.")
    if few:
        method += (f" † fewer than {MIN_BOOTSTRAP_RUNS} runs: the bracket is the range over seeds "
                   "of the per-seed increase, not a confidence interval.")
    if any(r.get("left_out") for rows in tables.values() for r in rows):
        method += (" Runs: the seeds paired (a seed one method did not measure is left out of "
                   "that row, and its verdict names it).")
    return ("\n".join(lines) + "\n\n" + note + " " + method + "\n\n**Verdicts** (written by code "
            "from the intervals above):\n\n" + "\n".join(sentences) + "\n")


def markdown_table(rows: list[dict], floatfmt: str = "{:.3g}") -> str:
    """`rows` (dicts with the same keys) as a markdown table, floats through `floatfmt`."""
    if not rows:
        raise ValueError("markdown_table needs at least one row")
    keys = list(rows[0])
    cell = lambda v: floatfmt.format(v) if isinstance(v, float) else str(v)  # noqa: E731
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(cell(r[k]) for k in keys) + " |" for r in rows]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------- learners (notebooks 01, 03, 04)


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


def learners_summary(rows: list[dict], learned: dict[str, bool] | None = None) -> str:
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
