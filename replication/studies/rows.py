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

INTERVALS = {"paired": stats.paired_bootstrap, "crossed": stats.crossed_bootstrap}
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


def equivalence_rows(evidence: Evidence) -> list[Equivalence]:
    """The equivalence test of `Study.equivalence` on every endpoint of `Study.margins`
    (Bonferroni over them); empty where the study declares none."""
    study, settings = evidence.study, evidence.settings
    if not study.margins:
        return []
    seeds, (t, c) = list(settings.seeds), study.equivalence
    out = []
    for key, margin in study.margins.items():
        r = stats.equivalence(evidence.per_seed[t].loc[seeds, key],
                              evidence.per_seed[c].loc[seeds, key], margin, study.alpha,
                              tests=len(study.margins), resamples=settings.resamples,
                              seed=settings.stat_seed)
        out.append(Equivalence(endpoint=key, comparison=f"{t} vs {c}", **r,
                               confirmatory=study.is_fixed(settings)))
    return out


def field_rows(evidence: Evidence, keys: tuple[str, ...] | None = None) -> list[dict[str, Any]]:
    """Exploratory, as RL papers report (rliable's definitions): per endpoint of `keys` (default:
    every one with a per-seed value) and method, the IQM with a 95 % bootstrap interval over runs;
    per comparison, the probability of improvement (a run of the treatment beats a run of the
    control, unpaired)."""
    study, settings = evidence.study, evidence.settings
    seeds = list(settings.seeds)
    keys = keys or tuple(e.key for e in study.endpoints if e.key in
                         next(iter(evidence.per_seed.values())).columns)
    out = []
    for key in keys:
        scores = {m: evidence.per_seed[m].loc[seeds, key].to_numpy(np.float64)
                  for m in evidence.per_seed}
        for method, values in scores.items():
            r = stats.iqm_interval(values, resamples=settings.resamples, seed=settings.stat_seed)
            out.append({"endpoint": key, "what": f"IQM, {method}", **r})
        for t, c in study.comparisons:
            out.append({"endpoint": key, "what": f"P(improvement), {t} over {c}",
                        "estimate": stats.probability_of_improvement(scores[t], scores[c]),
                        "low": None, "high": None})
    return out
