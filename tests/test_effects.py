"""The typed effect rows (`replication.analysis.effects`)."""

import dataclasses
import json

import numpy as np
import pytest

from replication import protocol
from replication.analysis import effects, stats
from replication.experiment.paths import FIGURES


def _measured(claims=("apc", "apc", "reward")):
    g = np.random.default_rng(3)
    p = protocol.PROTOCOL.scaled(permutations=500, resamples=200)
    e = protocol.endpoint("reward")
    out = []
    for i, claim in enumerate(claims):
        t, c = 10 + i + g.normal(0, 1, 12), 10 + g.normal(0, 1, 12)
        out.append({**effects.measure(e, ("coverage", "baseline"), t, c, p,
                                      stats.paired_bootstrap, None), "claim": claim})
    return out


def test_adjust_holm_adjusts_within_each_family_only():
    measured = _measured()
    rows = effects.adjust(measured, ("apc", "reward"), confirmatory=False)
    apc = [m["p"] for m in measured[:2]]
    assert [r.p_holm for r in rows[:2]] == pytest.approx(list(stats.holm(apc)))
    assert rows[2].p_holm == measured[2]["p"]  # a family of one is not adjusted
    assert all(r.sign in effects.SIGNS and r.magnitude is None for r in rows)


def test_a_row_of_no_family_is_refused_by_its_claim():
    with pytest.raises(ValueError, match="'coverage'"):
        effects.adjust(_measured(("apc", "coverage")), ("apc", "reward"), confirmatory=True)


def test_rows_are_frozen_and_a_missing_row_is_named():
    rows = effects.adjust(_measured(), ("apc", "reward"), confirmatory=False,
                          row=effects.NumberedEffect, protocol=2, min_step=20)
    with pytest.raises(dataclasses.FrozenInstanceError):
        rows[0].estimate = 0.0
    assert effects.row_of(rows, "reward", ("coverage", "baseline")) is rows[0]
    with pytest.raises(KeyError, match="'lattice' for coverage vs uniform"):
        effects.row_of(rows, "lattice", ("coverage", "uniform"))


@pytest.mark.parametrize("name, row", [("verdict_rows", effects.Effect),
                                       ("protocol2_rows", effects.NumberedEffect),
                                       ("protocol3_rows", effects.NumberedEffect)])
def test_the_committed_rows_files_hold_exactly_the_fields_of_their_row_type(name, row):
    committed = json.loads((FIGURES / f"{name}.json").read_text())["rows"]
    assert committed, f"figures/{name}.json holds no rows"
    fields = {f.name for f in dataclasses.fields(row)}
    assert all(set(r) == fields for r in committed)
    assert [row(**r) for r in committed][0].endpoint == committed[0]["endpoint"]
