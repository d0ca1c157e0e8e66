"""Every sentence and table the analysis publishes, written from its rows.

The statistics live elsewhere and return rows: the confirmatory protocols' typed rows
(`replication.analysis.effects`: `Effect`, `NumberedEffect`, `Equivalence`), the headline's and
the learners' effect dicts (`replication.analysis.report`, `replication.analysis.learning`). This
module only reads them: each function turns rows into markdown or plain sentences, so a verdict's
wording has one owner and can be checked against the numbers it quotes.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Any

from replication.analysis.effects import (OPPOSITE, REPLICATES, UNDECIDED, Effect, Equivalence,
                                          NumberedEffect, row_of)
from replication.analysis.learning import SOLVED
from replication.analysis.stats import MIN_BOOTSTRAP_RUNS
from replication.protocol import ALPHA, ENDPOINTS, FAMILIES, PAPER
from replication.protocol2 import ENDPOINTS as ENDPOINTS2, PAPER as PAPER2
from replication.protocol3 import ENDPOINTS as ENDPOINTS3

__all__ = ["verdict_markdown", "verdict_summary", "verdict_plain", "row_cells", "NAMES",
           "PAPER_READING", "CLAIMS2", "CLAIMS3", "protocol_table", "protocol2_markdown",
           "protocol2_plain", "protocol3_markdown", "protocol3_plain", "said",
           "sensitivity2_markdown", "power_markdown", "interval_cell", "judgement", "too_few",
           "pairs_note", "headline_verdict", "number_cell", "headline_markdown", "markdown_table",
           "OUTSIDE_LIMIT", "LEFT_OUT_WHY", "METRIC_NAMES", "effect_verdict", "effects_markdown",
           "learners_summary", "solved_markdown", "task_verdicts", "score_verdict",
           "score_markdown"]


# ----------------------------------------------------------------------------- the first protocol


NAMES = {"episodes_to_solve": "episodes to the first greedy evaluation at or above 475"}
"""How the table names an endpoint where the protocol's name says less than the number is."""


PAPER_READING = {
    "consistent with the paper's magnitude": "our 95 % CI holds it",
    "smaller than the paper's": "our 95 % CI excludes it (lies below)",
    "larger than the paper's": "our 95 % CI excludes it (lies above)",
    "opposite sign": "our 95 % CI lies on the other side of 0",
}
"""What each `stats.magnitude_verdict` label says of the paper's estimate and our interval."""


def _p_cell(p: float) -> str:
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}" if p < 0.01 else f"{p:.3f}"


def _interval(r: Effect, low: str, high: str, fmt: str, unit: str = "") -> str:
    lo, hi = getattr(r, low), getattr(r, high)
    if r.interval == "degenerate":
        return f"{lo:{fmt}}{unit} (no interval: every resample equal)"
    return f"[{lo:{fmt}}, {hi:{fmt}}]"


def _sentence(r: Effect) -> str:
    if not r.paper:
        return r.sign
    text = f"{r.sign}; the paper's +{r.paper:.1f} %: {PAPER_READING[r.magnitude]}"
    if r.unit == "percentage points":  # the same number read as points
        inside = r.difference_low <= r.paper <= r.difference_high
        text += (f"; read as +{r.paper:.1f} pp, our difference's CI "
                 f"{'holds' if inside else 'excludes'} it")
    return text


def row_cells(r: Effect) -> str:
    """A table row's cells from its endpoint on: endpoint, comparison, paper, increase [CI],
    difference [CI], Holm p, verdict (the cells every protocol's table shares)."""
    unit = {"percentage points": "pp"}.get(r.unit, r.unit)
    return (f"{NAMES.get(r.endpoint, r.name)} | {r.method} vs {r.control} | "
            f"{'+%.1f %%' % r.paper if r.paper else '—'} | "
            f"{r.estimate:+.1f} % {_interval(r, 'low', 'high', '+.1f')} | "
            f"{r.difference:+.3g} {unit} "
            f"{_interval(r, 'difference_low', 'difference_high', '+.3g')} | "
            f"{_p_cell(r.p_holm)} | {_sentence(r)} |")


def verdict_markdown(rows: list[Effect], note: str,
                     censored: dict[str, tuple[int, int]] | None = None) -> str:
    """The verdict table (claim, paper, ours [CI], Holm-adjusted p, verdict), then how it was
    computed, how many runs never reached 475 (`censoring`, when given) and `note`. Rows of a
    protocol other than `PROTOCOL` are headed as exploratory."""
    head = ("" if all(r.confirmatory for r in rows) else
            "**Not the confirmatory protocol** (another scale or settings): exploratory rows, "
            "not a verdict.\n\n")
    lines = ["| claim | endpoint | comparison | paper | ours: increase [95 % CI] | "
             "difference [95 % CI] | p (Holm) | verdict |", "|" + "---|" * 8]
    for r in rows:
        lines.append(f"| {'+19.5 % APC' if r.claim == 'apc' else '+42.3 % reward'} | "
                     + row_cells(r))
    first = rows[0]
    how = (f"Each row: {first.seeds} seeds per method, paired by seed. Intervals: paired "
           "percentile bootstrap over seeds; the balanced-map rows resample seeds and the "
           f"{max(r.maps for r in rows)} map seeds independently (a crossed bootstrap, so "
           "the map-to-map variance is in the interval). p: two-sided sign-flip permutation "
           f"test of the per-seed differences ({first.test}), Holm-adjusted within each "
           f"claim's family ({sum(r.claim == 'apc' for r in rows)} APC rows, "
           f"{sum(r.claim == 'reward' for r in rows)} reward rows); a sign is established "
           f"at Holm p < {ALPHA}. The balanced-map rows answer two questions: their interval "
           "also resamples the map seeds (would other maps give this?), their p tests the "
           "per-seed differences averaged over these maps (it holds the maps fixed). The "
           "paper's +19.5 % and +42.3 % are read as relative increases (our 'increase' column); "
           "where a row is in percentage points, the verdict also reads them as points. "
           "Episodes to 475: fewer is better; a run whose greedy evaluations never reach 475 "
           "counts as the budget")
    if censored:
        how += " (" + ", ".join(f"{m}: {runs - reached} of {runs} runs never reached it"
                                for m, (reached, runs) in censored.items()) + ")"
    how += "."
    questions = "\n".join(f"- *{e.name}*: {e.question}" for e in ENDPOINTS)
    return (head + "\n".join(lines) + "\n\n" + how + " " + note
            + "\n\nThe question each endpoint answers:\n\n" + questions + "\n")


def _established(rows: list[Effect]) -> str:
    """How many rows establish each direction, naming the ones that establish the other."""
    better = [r for r in rows if r.sign == REPLICATES]
    worse = [r for r in rows if r.sign == OPPOSITE]
    text = f"better on {len(better)} of {len(rows)} endpoints"
    if worse:
        text += (f", worse on {len(worse)} (" + "; ".join(
            f"{NAMES.get(r.endpoint, r.name)} {r.estimate:+.1f} %" for r in worse) + ")")
    return text


def _paper_metric(rows: list[Effect]) -> str:
    """The row of the paper's own measure, in words: does it replicate, and where does the
    paper's estimate lie against our interval."""
    r = next(r for r in rows if r.paper)
    replicates = {REPLICATES: "replicates in sign", UNDECIDED:
                  "does not replicate (no sign established)", OPPOSITE:
                  "does not replicate (the opposite sign is established)"}[r.sign]
    return (f"On the paper's own measure ({r.name.split(' (')[0]}) the claim {replicates}: "
            f"{r.estimate:+.1f} % [{r.low:+.1f}, {r.high:+.1f}], Holm p "
            f"{_p_cell(r.p_holm)}; the paper's +{r.paper:.1f} %: "
            f"{PAPER_READING[r.magnitude]}")


OTHER_QUESTIONS = {
    "reward": ("The other reward rows ask other questions than the paper's metric (how good the "
               "best network is, how soon a greedy evaluation reaches 475, the greedy return "
               "over the first 400 episodes, a window chosen from the exploratory seeds 0-49), "
               "so they are not counted as support for the paper's +42.3 %."),
}
"""What a claim's other rows do not show, said beside its summary."""


def _verdict_claim(rows: list[Effect], claim: str) -> str:
    mine = [r for r in rows if r.claim == claim]
    per_pair = "; ".join(f"{pair[0]} vs {pair[1]}: "
                         + _established([r for r in mine if (r.method, r.control) == pair])
                         for pair in dict.fromkeys((r.method, r.control) for r in mine))
    text = (f"**{'Claim 1, +19.5 % APC' if claim == 'apc' else 'Claim 2, +42.3 % reward'}**: "
            f"{_paper_metric(mine)}. Across its endpoints (Holm p < {ALPHA}), {per_pair}.")
    return text + (" " + OTHER_QUESTIONS[claim] if claim in OTHER_QUESTIONS else "")


def verdict_summary(rows: list[Effect]) -> str:
    """What the verdict table says, one sentence per claim, written from its rows."""
    seeds = rows[0].seeds
    kind = ("fresh confirmatory seeds" if all(r.confirmatory for r in rows)
            else "seeds of a protocol other than the fixed one (exploratory)")
    return (f"On {seeds} {kind} per method: "
            + " ".join(_verdict_claim(rows, claim) for claim in FAMILIES) + "\n")


def _apc_plain(rows: list[Effect]) -> str:
    paper = row_of(rows, "apc_per_batch", ("coverage", "baseline"))
    against_uniform = [r for r in rows if r.claim == "apc" and r.control == "uniform"]
    if paper.sign != REPLICATES:
        return (f"Coverage maximization does not raise APC on the paper's measure "
                f"({paper.estimate:+.1f} %, no sign established).")
    text = (f"Coverage maximization raises APC over the env's own starts "
            f"({paper.estimate:+.1f} % on the paper's measure, where the paper reports "
            f"+{PAPER['apc']:.1f} %)")
    if not any(r.sign == REPLICATES for r in against_uniform):
        text += (", but starting the episodes uniformly over the same box does as well: the RRT "
                 "adds nothing we could show")
        worse = [r for r in against_uniform if r.sign == OPPOSITE]
        if worse:
            text += f" (uniform starts even do better on {len(worse)} of {len(against_uniform)})"
    return text + "."


def _reward_plain(rows: list[Effect]) -> str:
    paper = row_of(rows, "reward", ("coverage", "baseline"))
    found = {REPLICATES: "replicates in sign", UNDECIDED: "does not replicate",
             OPPOSITE: "does not replicate (the opposite is established)"}
    text = (f"The +{PAPER['reward']:.1f} % reward claim {found[paper.sign]} on the "
            f"paper's metric, the training return of the last 100 episodes "
            f"({paper.estimate:+.1f} % [{paper.low:+.1f}, {paper.high:+.1f}]).")
    sooner = row_of(rows, "episodes_to_solve", ("coverage", "baseline"))
    if sooner.sign == REPLICATES:
        text += (" Coverage runs do reach a greedy return of 475 sooner, a question the paper "
                 "did not ask.")
    return text


def verdict_plain(rows: list[Effect]) -> str:
    """The verdict in two or three plain sentences, written from the table's rows, for the top
    of the README (no term the table has not defined yet)."""
    kind = "" if all(r.confirmatory for r in rows) else "(Exploratory rows.) "
    return kind + _apc_plain(rows) + " " + _reward_plain(rows) + "\n"


# ----------------------------------------------------------------------- the numbered protocols


CLAIMS2 = {"coverage": "agent coverage", "reward": "+42.3 % reward"}
"""How the table names each family."""


def protocol_table(rows: list[NumberedEffect], claims: dict[str, str], which: str) -> str:
    """A numbered protocol's rows as a table (its number, the question of each row's family by
    `claims`, then the cells every protocol's table shares), headed as exploratory unless every
    row is `which` protocol as fixed."""
    head = ("" if all(r.confirmatory for r in rows) else
            f"**Not {which} as fixed** (another scale or settings): exploratory rows, not a "
            "verdict.\n\n")
    lines = ["| protocol | question | endpoint | comparison | paper | ours: increase [95 % CI] | "
             "difference [95 % CI] | p (Holm) | verdict |", "|" + "---|" * 9]
    lines += [f"| {r.protocol} | {claims[r.claim]} | " + row_cells(r) for r in rows]
    return head + "\n".join(lines)


def protocol2_markdown(rows: list[NumberedEffect], equivalence: list[Equivalence],
                       note: str) -> str:
    """The second protocol's table (every row marked ``protocol 2``), the equivalence test, how
    both were computed, and `note`."""
    table = protocol_table(rows, CLAIMS2, "the second protocol")
    eq = ["| endpoint | comparison | increase | interval | margin | equivalent? |",
          "|" + "---|" * 6]
    for r in equivalence:
        eq.append(f"| {r.endpoint} | {r.comparison} | {r.estimate:+.1f} % | "
                  f"{100 * r.confidence:.2f} %: [{r.low:+.1f}, {r.high:+.1f}] | "
                  f"±{r.margin:g} % | {'yes' if r.equivalent else 'not shown'} |")
    first = rows[0]
    how = (f"Each row: {first.seeds} seeds per method (200-249, never used before), paired "
           "by seed, Double DQN. Intervals: paired percentile bootstrap over seeds. p: two-sided "
           f"sign-flip permutation test ({first.test}), Holm-adjusted within each family "
           f"({sum(r.claim == 'coverage' for r in rows)} agent-coverage rows, "
           f"{sum(r.claim == 'reward' for r in rows)} reward rows). Agent coverage counts only "
           f"the stored states at step {first.min_step} of their episode or later.")
    eq_how = ("Equivalence (two one-sided tests by interval inclusion, Bonferroni over the "
              f"{len(equivalence)} endpoints): coverage and uniform starts are called equivalent "
              "on an endpoint when the interval lies inside the margin, half the paper's "
              "claimed effect; 'not shown' is not evidence of a difference.")
    questions = "\n".join(f"- *{e.name}*: {e.question}" for e in ENDPOINTS2)
    return (table + "\n\n" + how + " " + note + "\n\n"
            + "\n".join(eq) + "\n\n" + eq_how
            + "\n\nThe question each endpoint answers:\n\n" + questions + "\n")


def said(r: Effect) -> str:
    """A row's sign, increase, interval and Holm p, as a sentence's words."""
    word = {REPLICATES: "higher", OPPOSITE: "lower",
            UNDECIDED: "no difference established"}[r.sign]
    return (f"{word} ({r.estimate:+.1f} % [{r.low:+.1f}, {r.high:+.1f}], Holm p "
            f"{_p_cell(r.p_holm)})")


def protocol2_plain(rows: list[NumberedEffect], equivalence: list[Equivalence]) -> str:
    """The second protocol in plain sentences, written from its rows."""
    row = partial(row_of, rows)
    kind = "" if all(r.confirmatory for r in rows) else "(Exploratory rows.) "
    late = rows[0].min_step
    lattice, apc = (row(k, ("coverage", "baseline")) for k in ("agent_lattice", "agent_apc"))
    beats = all(r.sign == REPLICATES for r in (lattice, apc))
    text = (f"Counting only the states the agent reached from step {late} of its episodes on, "
            f"coverage maximization {'beats' if beats else 'against'} the env's own starts: "
            f"lattice cells {said(lattice)}, per-batch APC {said(apc)}.")
    over_uniform = [row(k, ("coverage", "uniform")) for k in ("agent_lattice", "agent_apc")]
    if not any(r.sign == REPLICATES for r in over_uniform):
        text += " Uniform starts over the same box do as well: the RRT adds nothing we could show."
    reward = row("reward", ("coverage", "baseline"))
    text += (f" Under Double DQN the +{PAPER2['reward']:.1f} % reward claim does not replicate "
             f"on the paper's metric: {said(reward)}." if reward.sign != REPLICATES
             else f" Under Double DQN the paper's reward metric is {said(reward)}.")
    names = {e.key: e.name.split(": ", 1)[-1] for e in ENDPOINTS2}
    shown = [names[r.endpoint] for r in equivalence if r.equivalent]
    text += (f" Coverage and uniform starts are shown equivalent, within half the paper's "
             f"effect, on {len(shown)} of {len(equivalence)} endpoints"
             + (f" ({'; '.join(shown)})." if shown else "."))
    return kind + text + "\n"


def sensitivity2_markdown(rows: list[dict]) -> str:
    """The sensitivity grid as a table (exploratory)."""
    lines = ["| setting | cell side | seeds | coverage APC % | baseline APC % | increase [95 % CI] "
             "| p (unadjusted) | the paper's +19.5 % |", "|" + "---|" * 8]
    for r in rows:
        lines.append(f"| {r['setting']} | {r['cell_size']:g} | {r['seeds']} | "
                     f"{r['coverage APC %']:.1f} | {r['baseline APC %']:.1f} | "
                     f"{r['estimate']:+.1f} % [{r['low']:+.1f}, {r['high']:+.1f}] | "
                     f"{r['p']:.3g} | {PAPER_READING[r['paper']]} |")
    return "\n".join(lines) + "\n"


def power_markdown(rows: list[dict], source: str | Path) -> str:
    """The power table with what it assumes."""
    lines = ["| endpoint | comparison | first-study stand-in | sd of paired differences | "
             "level (Holm's strictest) | detectable effect (80 % power) |", "|" + "---|" * 6]
    for r in rows:
        lines.append(f"| {r['endpoint']} | {r['comparison']} | {r['stand-in']} | "
                     f"{r['sd of differences']:.3g} | {r['alpha']:.4f} | {r['detectable']:.3g} "
                     f"({r['detectable %']:.1f} % of the control's mean {r['control mean']:.3g}) |")
    return ("\n".join(lines) + f"\n\nAt n = {rows[0]['seeds']} seeds per method, paired, "
            "two-sided, t approximation (`replication.analysis.stats.minimum_detectable_effect`); "
            "level: alpha / m, the level Holm's smallest p must pass in a family of m rows "
            f"(coverage 6, reward 9). sd: the first study's per-seed differences ({source}), "
            "under the classic DQN and every stored state: planning numbers for endpoints that "
            "count only the agent's states under Double DQN.\n")


# --------------------------------------------------------------------- the highway protocol (3)


CLAIMS3 = {"coverage": "highway: coverage up", "reward": "highway: reward up"}
"""How the table names each family: the two directions of the paper's sentence."""


def protocol3_markdown(rows: list[NumberedEffect], note: str) -> str:
    """The highway protocol's table (every row marked ``protocol 3``), how it was computed, and
    `note`."""
    table = protocol_table(rows, CLAIMS3, "the highway protocol")
    first = rows[0]
    how = (f"Each row: {first.seeds} seeds per method (300-319, never used before), paired "
           "by seed, highway-fast-v0, highway-env's DQN recipe. Intervals: paired percentile "
           f"bootstrap over seeds. p: two-sided sign-flip permutation test ({first.test}), "
           "Holm-adjusted within each family "
           f"({sum(r.claim == 'coverage' for r in rows)} coverage rows, "
           f"{sum(r.claim == 'reward' for r in rows)} reward rows). The balanced-map rows "
           "average each seed's APC over the maps. The paper reports no number for highway-env "
           "(one run, its Figure 4), so the paper column is empty and the verdict is the sign.")
    questions = "\n".join(f"- *{e.name}*: {e.question}" for e in ENDPOINTS3)
    return (table + "\n\n" + how + " " + note
            + "\n\nThe question each endpoint answers:\n\n" + questions + "\n")


def protocol3_plain(rows: list[NumberedEffect]) -> str:
    """The highway protocol in plain sentences, written from its rows."""
    row = partial(row_of, rows)
    kind = "" if all(r.confirmatory for r in rows) else "(Exploratory rows.) "
    claim = ("coverage", "baseline")
    balanced, agent = row("apc_balanced", claim), row("agent_apc", claim)
    up = [r for r in (balanced, agent) if r.sign == REPLICATES]
    text = (f"On highway-env we compare coverage maximization with the env's own starts. "
            f"APC under balanced maps: {said(balanced)}; the agent's APC from step "
            f"{rows[0].min_step}: {said(agent)}. ")
    text += ("The paper's coverage claim holds here on both measures." if len(up) == 2 else
             "The paper's coverage claim holds on one of the two measures." if up else
             "The paper's coverage claim is not supported on either measure.")
    over_uniform = [row(k, ("coverage", "uniform")) for k in ("apc_balanced", "agent_apc")]
    if not any(r.sign == REPLICATES for r in over_uniform):
        text += " Over uniform starts in the same box, the RRT adds no coverage we could show."
    reward = [row(k, claim) for k in ("reward", "greedy_best", "greedy_early", "greedy_late")]
    names = {e.key: e.name for e in ENDPOINTS3}
    listed = "; ".join(f"{names[r.endpoint]}: {said(r)}" for r in reward)
    text += f" Reward — {listed}."
    return kind + text + "\n"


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
