"""A study's evidence as typed rows: every endpoint for every comparison, paired by seed, Holm
within its family (`rows`); the equivalence test of its margins (`equivalence_rows`); and the
field's descriptive statistics of every endpoint (`field_rows`, exploratory).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from replication.analysis import stats
from replication.analysis.effects import Effect, Equivalence, adjust, measure
from replication.studies.spec import Evidence

__all__ = ["INTERVALS", "rows", "equivalence_rows", "field_rows"]

INTERVALS = {"paired": stats.paired_bootstrap, "crossed": stats.crossed_bootstrap,
             "studentized": stats.studentized_bootstrap}
"""`Study.interval` -> the bootstrap of every row."""


def rows(evidence: Evidence) -> list[Effect]:
    """Every endpoint for every comparison of the study (`effects.measure`), Holm-adjusted within
    its family, with its sign verdict and, on the paper's comparison of an endpoint that measures
    the paper's claim, where the paper's number lies (`effects.adjust`)."""
    study, settings = evidence.study, evidence.settings
    bootstrap = INTERVALS[study.interval]
    measured = []
    for e in study.endpoints:
        for pair in study.comparisons:
            t, c = evidence.values(e, pair)
            if study.interval == "crossed" and t.ndim == 1:
                t, c = t[None], c[None]
            compared = (e.paper is not None and pair == study.paper_comparison
                        and e.key not in study.not_compared)
            measured.append(measure(e, pair, t, c, settings, bootstrap,
                                    e.paper if compared else None, study.confidence))
    return adjust(measured, tuple(study.families), study.is_fixed(settings), study.alpha,
                  study=study.name)


def _margin_power(t: np.ndarray, c: np.ndarray, margin: float, level: float,
                  two_sided: bool) -> float:
    """Power at this n and sd of the paired percent differences, were the true increase 0: one
    one-sided test at `level` (non-inferiority), or both (equivalence)."""
    se_sd = 100 * np.std((t - (t.mean() / c.mean()) * c) / abs(c.mean()), ddof=1)
    one = stats.non_inferiority_power(se_sd, margin, len(t), level)
    return max(0.0, 2 * one - 1) if two_sided else one


def equivalence_rows(evidence: Evidence) -> list[Equivalence]:
    """The equivalence test of `Study.equivalence` on every endpoint of `Study.margins`, and the
    non-inferiority test of `Study.paper_comparison` on every endpoint of
    `Study.non_inferiority` (Bonferroni within each kind); empty where the study declares
    neither."""
    study, settings = evidence.study, evidence.settings
    seeds, out = list(settings.seeds), []
    tests = (("equivalence", study.margins, study.equivalence, stats.equivalence),
             ("non-inferiority", study.non_inferiority, study.paper_comparison,
              stats.non_inferiority))
    for kind, margins, pair, test in tests:
        for key, margin in margins.items():
            t, c = (evidence.per_seed[m].loc[seeds, key].to_numpy(np.float64) for m in pair)
            r = test(t, c, margin, study.alpha, tests=len(margins),
                     resamples=settings.resamples, seed=settings.stat_seed)
            shown = r.pop("equivalent", None)
            shown = r.pop("shown", shown)
            power = _margin_power(t, c, margin, study.alpha / len(margins),
                                  kind == "equivalence")
            out.append(Equivalence(kind=kind, endpoint=key, comparison=f"{pair[0]} vs {pair[1]}",
                                   **r, shown=bool(shown), power=power,
                                   confirmatory=study.is_fixed(settings)))
    return out


def field_rows(evidence: Evidence, keys: tuple[str, ...] | None = None) -> list[dict[str, Any]]:
    """Exploratory, as RL papers report (rliable's definitions): per endpoint of `keys` (default:
    every one with a per-seed value) and method, the IQM with a 95 % bootstrap interval over
    runs; per comparison, the probability of improvement (a run of the treatment beats a run of
    the control, unpaired) with its stratified bootstrap interval."""
    study, settings = evidence.study, evidence.settings
    seeds = list(settings.seeds)
    columns = next(iter(evidence.per_seed.values())).columns
    keys = keys or tuple(e.key for e in study.endpoints if e.key in columns)
    kw = dict(resamples=settings.resamples, seed=settings.stat_seed)
    out = []
    for key in keys:
        scores = {m: evidence.per_seed[m].loc[seeds, key].to_numpy(np.float64)
                  for m in evidence.per_seed}
        for method, values in scores.items():
            out.append({"endpoint": key, "what": f"IQM, {method}",
                        **stats.iqm_interval(values, **kw)})
        for t, c in study.comparisons:
            out.append({"endpoint": key, "what": f"P(improvement), {t} over {c}",
                        **stats.probability_of_improvement_interval(scores[t], scores[c], **kw)})
    return out
