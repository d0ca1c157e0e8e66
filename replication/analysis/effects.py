"""Typed effect rows of the confirmatory studies: what a comparison measured, as frozen data.

`measure` computes one endpoint's comparison (intervals, test); `adjust` Holm-adjusts a study's
measurements within each family and gives them their verdicts, returning `Effect` rows that name
their study. Every table and sentence about them is written by `replication.studies.render` and
the studies' own modules; rows reach JSON through `as_dicts`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Callable

import numpy as np

from replication.analysis import stats

__all__ = ["Effect", "Equivalence", "ALPHA", "sign_verdict", "measure", "adjust", "row_of",
           "as_dicts", "SIGNS", "REPLICATES", "UNDECIDED", "OPPOSITE"]

ALPHA = 0.05
"""The family-wise error rate a sign is established at, unless a study sets its own."""

SIGNS = REPLICATES, UNDECIDED, OPPOSITE = ("sign replicates", "sign not established",
                                           "opposite sign established")
"""The verdicts `sign_verdict` gives, in that order: better, undecided, worse."""


@dataclass(frozen=True)
class Effect:
    """One endpoint compared between two methods paired by seed, after Holm within its family."""

    study: str
    """The registered name of the study the row belongs to."""
    family: str
    """Its Holm family (``apc``, ``reward``, ``coverage``...)."""
    endpoint: str
    """The endpoint's key in its study."""
    name: str
    """The endpoint's name as the tables print it."""
    question: str
    """The question the row's number answers."""
    method: str
    """The treatment."""
    control: str
    """The control."""
    unit: str
    """The unit of `difference` (``percentage points``, ``episodes``...)."""
    higher_is_better: bool
    """False for a time to a threshold: a negative increase is then the better outcome."""
    paper: float | None
    """The paper's reported increase, percent, where this row holds a value of the paper's own
    measure; else None."""
    estimate: float
    """Increase of the treatment over the control, percent of the control's mean."""
    low: float
    """Lower end of the 95 % interval of `estimate`."""
    high: float
    """Upper end of the 95 % interval of `estimate`."""
    interval: str
    """How the interval was computed (``percentile``; ``degenerate`` when every resample agreed)."""
    difference: float
    """Treatment mean minus control mean, in `unit`."""
    difference_low: float
    """Lower end of the 95 % interval of `difference`."""
    difference_high: float
    """Upper end of the 95 % interval of `difference`."""
    treatment_mean: float
    """The treatment's mean over seeds (and maps)."""
    control_mean: float
    """The control's mean over seeds (and maps)."""
    seeds: int
    """Seeds per method."""
    maps: int
    """Map seeds the interval resamples (1 but for the balanced maps of the first study)."""
    p: float
    """Two-sided sign-flip p of the per-seed differences, unadjusted."""
    test: str
    """The test's method, as `stats.sign_flip_test` names it."""
    p_holm: float
    """`p` after Holm within the row's family."""
    sign: str
    """`sign_verdict` of `estimate` at Holm `p_holm` (one of `SIGNS`)."""
    magnitude: str | None
    """`stats.magnitude_verdict` of the interval and `paper`; None where `paper` is None."""
    confirmatory: bool
    """Whether the study ran as fixed (else the row is exploratory)."""


@dataclass(frozen=True)
class Equivalence:
    """A margin test of a paired percent increase by interval inclusion: two one-sided tests
    inside ±`margin` (``equivalence``, `stats.equivalence`), or one above -`margin`
    (``non-inferiority``, `stats.non_inferiority`)."""

    kind: str
    """``equivalence`` or ``non-inferiority``."""
    endpoint: str
    """The endpoint's key."""
    comparison: str
    """``treatment vs control``."""
    estimate: float
    """Paired percent increase."""
    low: float
    """Lower end of the (1 - 2 alpha / tests) interval."""
    high: float
    """Upper end of that interval: the most the treatment adds that the data allow."""
    confidence: float
    """The interval's level."""
    margin: float
    """The margin, percent."""
    shown: bool
    """Whether the interval lies inside the margin (equivalence) or above -margin."""
    power: float
    """The test's power at this study's n and sd of paired percent differences, were the true
    increase 0 (t approximation)."""
    confirmatory: bool
    """Whether the study ran as fixed."""


def sign_verdict(estimate: float, p_holm: float, higher_is_better: bool = True,
                 alpha: float = ALPHA) -> str:
    """Whether the effect's direction is established at `alpha` after Holm: "replicates" when the
    treatment is better, "opposite sign" when it is worse, else "not established"."""
    if p_holm >= alpha:
        return UNDECIDED
    better = estimate > 0 if higher_is_better else estimate < 0
    return REPLICATES if better else OPPOSITE


def measure(e: Any, pair: tuple[str, str], t: np.ndarray, c: np.ndarray, settings: Any,
            bootstrap: Callable, paper: float | None, confidence: float = 0.95) -> dict[str, Any]:
    """The measured fields of one comparison of endpoint `e` (a study's ``Endpoint``): `t`, `c`
    per seed (or (maps, seeds) for `stats.crossed_bootstrap`), percent and difference intervals
    by `bootstrap` at `confidence`, the sign-flip test of the per-seed (map-mean) differences;
    `settings` gives the resamples, permutations and their seed."""
    kw = dict(confidence=confidence, resamples=settings.resamples, seed=settings.stat_seed)
    percent = bootstrap(t, c, "percent", **kw)
    difference = bootstrap(t, c, "difference", **kw)
    per_seed = (t.mean(axis=0) - c.mean(axis=0)) if t.ndim == 2 else t - c
    test = stats.sign_flip_test(per_seed, settings.permutations, settings.stat_seed)
    return {"family": e.family, "endpoint": e.key, "name": e.name, "question": e.question,
            "method": pair[0], "control": pair[1], "unit": e.unit,
            "higher_is_better": e.higher_is_better, "paper": paper,
            "estimate": percent["estimate"], "low": percent["low"], "high": percent["high"],
            "interval": percent["interval"], "difference": difference["estimate"],
            "difference_low": difference["low"], "difference_high": difference["high"],
            "treatment_mean": percent["treatment_mean"], "control_mean": percent["control_mean"],
            "seeds": int(t.shape[-1]), "maps": int(t.shape[0]) if t.ndim == 2 else 1,
            "p": test["p"], "test": test["method"]}


def adjust(measured: list[dict[str, Any]], families: tuple[str, ...], confirmatory: bool,
           alpha: float = ALPHA, study: str = "") -> list[Effect]:
    """`measured` (`measure` outputs) as `Effect` rows of `study`: Holm-adjusted within each of
    `families`, with the sign verdict at `alpha` and, where the row holds the paper's number, the
    magnitude verdict."""
    unknown = {m["family"] for m in measured} - set(families)
    if unknown:
        raise ValueError(f"rows of families {sorted(unknown)} belong to none of {families}")
    p_holm: dict[int, float] = {}
    for family in families:
        members = [i for i, m in enumerate(measured) if m["family"] == family]
        p_holm.update(zip(members, map(float, stats.holm([measured[i]["p"] for i in members]))))
    out = []
    for i, m in enumerate(measured):
        magnitude = (stats.magnitude_verdict(m["low"], m["high"], m["paper"])
                     if m["paper"] is not None else None)
        out.append(Effect(study=study, **m, p_holm=p_holm[i],
                          sign=sign_verdict(m["estimate"], p_holm[i], m["higher_is_better"],
                                            alpha),
                          magnitude=magnitude, confirmatory=confirmatory))
    return out


def as_dicts(rows: list[Any]) -> list[dict[str, Any]]:
    """Typed rows as the dicts their JSON files hold (``dataclasses.asdict``)."""
    return [asdict(r) for r in rows]


def row_of(rows: list[Effect], endpoint: str, pair: tuple[str, str]) -> Effect:
    """The row of `endpoint` for the comparison `pair` (treatment, control)."""
    found = [r for r in rows if r.endpoint == endpoint and (r.method, r.control) == pair]
    if not found:
        raise KeyError(f"no row of endpoint {endpoint!r} for {pair[0]} vs {pair[1]}")
    return found[0]
