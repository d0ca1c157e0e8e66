"""Every study's table and the words its sentences share, written from its rows and its `Study`:
seeds, scale, learner, env and family sizes are read from the spec and the settings, never
restated. A study's own sentences (`Study.plain`, `Study.texts`) live in its module and call
these.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from replication.analysis.effects import OPPOSITE, REPLICATES, UNDECIDED, Effect, Equivalence
from replication.studies.spec import Evidence

__all__ = ["PAPER_READING", "p_cell", "row_cells", "table", "said", "established",
           "smoke_label", "name_of", "words", "equivalence_bound", "field_table"]

PAPER_READING = {
    "consistent with the paper's magnitude": "our 95 % CI holds it",
    "smaller than the paper's": "our 95 % CI excludes it (lies below)",
    "larger than the paper's": "our 95 % CI excludes it (lies above)",
    "opposite sign": "our 95 % CI lies on the other side of 0",
}
"""What each `stats.magnitude_verdict` label says of the paper's estimate and our interval."""

NAMES = {"episodes_to_solve": "episodes to the first greedy evaluation at or above 475"}
"""How the table names an endpoint where its declared name says less than the number is."""


def words(evidence: Evidence) -> dict[str, Any]:
    """The facts an endpoint's name and question may quote (``{last_window}``...), from the
    settings: its study's window labels follow the real episode counts."""
    s = evidence.settings
    out = {f.name: getattr(s, f.name) for f in dataclasses.fields(s)}
    if hasattr(s, "map_seeds"):
        out["map_count"] = len(s.map_seeds)
    if hasattr(s, "episodes") and hasattr(s, "last"):  # a run shorter than `last` uses all
        out["last"] = min(s.last, s.episodes)
        out["last_window"] = f"{s.episodes - out['last'] + 1}-{s.episodes}"
    if hasattr(s, "episodes") and hasattr(s, "early_episodes"):
        out["early_window"] = f"1-{s.early_episodes}"
        out["late_window"] = f"{s.early_episodes + 1}-{s.episodes}"
    return out


def name_of(key: str, evidence: Evidence, field: str = "name", table: bool = False) -> str:
    """Endpoint `key`'s `field` (``name`` or ``question``) with the settings' facts filled in;
    in a table row (`table`), the fuller name of `NAMES` where there is one."""
    text = (NAMES.get(key) if table and field == "name" else None) or getattr(
        evidence.study.endpoint(key), field)
    try:
        return text.format_map(words(evidence))
    except KeyError as missing:
        raise ValueError(f"endpoint {key!r} of study {evidence.study.name!r} quotes {{{missing.args[0]}}} "
                         f"in its {field}, which its settings do not define: add the field or "
                         "say the number in words") from None


def p_cell(p: float) -> str:
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}" if p < 0.01 else f"{p:.3f}"


def _interval(r: Effect, low: str, high: str, fmt: str) -> str:
    lo, hi = getattr(r, low), getattr(r, high)
    if r.interval == "degenerate":
        return f"{lo:{fmt}} (no interval: every resample equal)"
    return f"[{lo:{fmt}}, {hi:{fmt}}]"


def _verdict_cell(r: Effect, alpha: float) -> str:
    text = r.sign + _governs(r, alpha)
    if not r.paper:
        return text
    text += f"; the paper's +{r.paper:.1f} %: {PAPER_READING[r.magnitude]}"
    if r.unit == "percentage points":  # the same number read as points
        inside = r.difference_low <= r.paper <= r.difference_high
        text += (f"; read as +{r.paper:.1f} pp, our difference's CI "
                 f"{'holds' if inside else 'excludes'} it")
    return text


def _governs(r: Effect, alpha: float) -> str:
    """Where the unadjusted 95 % interval and the Holm-adjusted test disagree, which governs."""
    excludes = r.low > 0 or r.high < 0
    if r.interval == "degenerate" or excludes == (r.sign != UNDECIDED):
        return ""
    if excludes:
        return (f" (the unadjusted 95 % CI excludes 0, but Holm's p {p_cell(r.p_holm)} >= "
                f"{alpha} governs)")
    return " (established by Holm's p; the unadjusted 95 % CI touches 0)"


def row_cells(r: Effect, evidence: Evidence) -> str:
    """A table row's cells from its endpoint on: endpoint, comparison, paper, increase [CI],
    difference [CI], Holm p, verdict."""
    unit = {"percentage points": "pp"}.get(r.unit, r.unit)
    return (f"{name_of(r.endpoint, evidence, table=True)} | {r.method} vs {r.control} | "
            f"{'+%.1f %%' % r.paper if r.paper else '—'} | "
            f"{r.estimate:+.1f} % {_interval(r, 'low', 'high', '+.1f')} | "
            f"{r.difference:+.3g} {unit} "
            f"{_interval(r, 'difference_low', 'difference_high', '+.3g')} | "
            f"{p_cell(r.p_holm)} | {_verdict_cell(r, evidence.study.alpha)} |")


def smoke_label(evidence: Evidence) -> str:
    """The line every text of a run at other settings than the study as fixed begins with
    (naming the settings that differ); empty at the fixed settings."""
    study, s = evidence.study, evidence.settings
    if study.is_fixed(s):
        return ""
    changed = [f"{f.name} {_short(getattr(s, f.name))} (fixed: {_short(getattr(study.settings, f.name))})"
               for f in dataclasses.fields(s) if getattr(s, f.name) != getattr(study.settings, f.name)]
    return (f"**Smoke scale, not evidence**: study {study.name!r} at settings other than those "
            f"fixed before its runs ({'; '.join(changed)}); every row below is exploratory.\n\n")


def _short(value: Any) -> str:
    if isinstance(value, tuple) and len(value) > 4 and value == tuple(range(value[0], value[-1] + 1)):
        return f"{value[0]}-{value[-1]}"
    return str(value)


def _margin_table(tests: list[Equivalence], kind: str) -> str:
    """The rows of one kind of margin test, with how they were computed."""
    mine = [r for r in tests if r.kind == kind]
    if not mine:
        return ""
    lines = ["| endpoint | comparison | increase | interval | margin | "
             f"{'equivalent' if kind == 'equivalence' else 'non-inferior'}? | "
             "the increase is at most | power (true increase 0) |", "|" + "---|" * 8]
    for r in mine:
        lines.append(f"| {r.endpoint} | {r.comparison} | {r.estimate:+.1f} % | "
                     f"{100 * r.confidence:.2f} %: [{r.low:+.1f}, {r.high:+.1f}] | "
                     f"{'±' if kind == 'equivalence' else '-'}{r.margin:g} % | "
                     f"{'yes' if r.shown else 'not shown'} | {equivalence_bound(r)} | "
                     f"{r.power:.2f} |")
    what = ("two one-sided tests by interval inclusion: the two methods are called equivalent "
            "on an endpoint when the interval lies inside the margin"
            if kind == "equivalence" else
            "one one-sided test by interval inclusion: the treatment is called non-inferior "
            "when the interval's lower end lies above minus the margin")
    how = (f"{kind.capitalize()} ({what}; Bonferroni over the {len(mine)} endpoints): 'not "
           "shown' is not evidence of a difference. The bound column reads the interval's upper "
           "end: the most the treatment adds that the data allow. Power: the chance the test "
           "shows it at this n and this spread, were the true increase 0.")
    return "\n".join(lines) + "\n\n" + how


def equivalence_bound(r: Equivalence) -> str:
    """A margin test's interval read as a bound on what the treatment adds."""
    return f"{r.high:+.1f} %"


def field_table(rows: list[dict]) -> str:
    """The IQM and probability-of-improvement rows (`replication.studies.rows.field_rows`)."""
    lines = ["| endpoint | statistic | estimate [95 % CI] |", "|---|---|---|"]
    lines += [f"| {r['endpoint']} | {r['what']} | {r['estimate']:.3g} [{r['low']:.3g}, "
              f"{r['high']:.3g}] |" for r in rows]
    return ("\n".join(lines) + "\n\nExploratory, as RL papers report them (rliable's "
            "definitions): the interquartile mean of the runs' scores with a percentile "
            "bootstrap over runs, and the probability that a run of the treatment beats a run "
            "of the control (unpaired; ties count one half) with a stratified bootstrap.\n")


def table(rows: list[Effect], equivalence: list[Equivalence], evidence: Evidence) -> str:
    """A study's table (one row per endpoint and comparison), how it was computed (`Study.how`),
    which notebook measured it, its equivalence test, its deviations from what it declared, and
    the question of each endpoint (`smoke_label` heads it away from the fixed settings)."""
    study = evidence.study
    lines = ["| claim | endpoint | comparison | paper | ours: increase [95 % CI] | "
             "difference [95 % CI] | p (Holm) | verdict |", "|" + "---|" * 8]
    lines += [f"| {study.families[r.family]} | " + row_cells(r, evidence) for r in rows]
    paper = any(e.paper is not None for e in study.endpoints)
    note = (f"Measured by `notebooks/{study.notebook}.ipynb` under `replication.studies."
            f"{study.name}`, fixed before these runs"
            + ("; the paper's column is its reported number, not ours" if paper else "") + ".")
    text = "\n".join(lines) + "\n\n" + study.how(rows, evidence)
    text += " " + note
    for kind in ("equivalence", "non-inferiority"):
        if any(r.kind == kind for r in equivalence):
            text += "\n\n" + _margin_table(equivalence, kind)
    if study.not_compared:
        text += "\n\n" + " ".join(
            f"Deviation from the study as declared: *{name_of(k, evidence)}* "
            f"was declared a value of the paper's claim, but its row is not compared with the "
            f"paper's number: {why}." for k, why in study.not_compared.items())
    questions = "\n".join(f"- *{name_of(e.key, evidence)}*: {name_of(e.key, evidence, 'question')}"
                          for e in study.endpoints)
    return text + "\n\nThe question each endpoint answers:\n\n" + questions + "\n"


def said(r: Effect) -> str:
    """A row's sign, increase, interval and Holm p, as a sentence's words."""
    word = {REPLICATES: "higher", OPPOSITE: "lower",
            UNDECIDED: "no difference established"}[r.sign]
    return (f"{word} ({r.estimate:+.1f} % [{r.low:+.1f}, {r.high:+.1f}], Holm p "
            f"{p_cell(r.p_holm)})")


def established(rows: list[Effect], evidence: Evidence) -> str:
    """How many rows establish each direction, naming the ones that establish the other."""
    better = [r for r in rows if r.sign == REPLICATES]
    worse = [r for r in rows if r.sign == OPPOSITE]
    text = f"better on {len(better)} of {len(rows)} endpoints"
    if worse:
        text += (f", worse on {len(worse)} (" + "; ".join(
            f"{name_of(r.endpoint, evidence, table=True)} {r.estimate:+.1f} %" for r in worse) + ")")
    return text
