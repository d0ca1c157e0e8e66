"""The typed effect rows (`replication.analysis.effects`)."""

import dataclasses

import numpy as np
import pytest

from replication.analysis import effects, stats
from replication.studies import study_spec


def _measured(families=("apc", "apc", "reward")):
    g = np.random.default_rng(3)
    study = study_spec("cartpole")
    settings = study.scaled({"permutations": 500, "resamples": 200})
    e = study.endpoint("reward")
    out = []
    for i, family in enumerate(families):
        t, c = 10 + i + g.normal(0, 1, 12), 10 + g.normal(0, 1, 12)
        out.append({**effects.measure(e, ("coverage", "baseline"), t, c, settings,
                                      stats.paired_bootstrap, None), "family": family})
    return out


def test_adjust_holm_adjusts_within_each_family_only():
    measured = _measured()
    rows = effects.adjust(measured, ("apc", "reward"), confirmatory=False, study="cartpole")
    apc = [m["p"] for m in measured[:2]]
    assert [r.p_holm for r in rows[:2]] == pytest.approx(list(stats.holm(apc)))
    assert rows[2].p_holm == measured[2]["p"]  # a family of one is not adjusted
    assert all(r.sign in effects.SIGNS and r.magnitude is None for r in rows)
    assert all(r.study == "cartpole" for r in rows)


def test_a_row_of_no_family_is_refused_by_its_family():
    with pytest.raises(ValueError, match="'coverage'"):
        effects.adjust(_measured(("apc", "coverage")), ("apc", "reward"), confirmatory=True)


def test_a_study_may_set_its_own_level():
    measured = _measured(("apc",))
    p = measured[0]["p"]
    strict, loose = (effects.adjust(measured, ("apc",), False, alpha=a)[0]
                     for a in (p / 2, min(1.0, 2 * p)))
    assert strict.sign == effects.UNDECIDED and loose.sign != effects.UNDECIDED


def test_rows_are_frozen_and_a_missing_row_is_named():
    rows = effects.adjust(_measured(), ("apc", "reward"), confirmatory=False)
    with pytest.raises(dataclasses.FrozenInstanceError):
        rows[0].estimate = 0.0
    assert effects.row_of(rows, "reward", ("coverage", "baseline")) is rows[0]
    with pytest.raises(KeyError, match="'lattice' for coverage vs uniform"):
        effects.row_of(rows, "lattice", ("coverage", "uniform"))
