"""Tests of replication.analysis.stats."""

import numpy as np
import pytest

from replication.analysis.stats import mean_band, percent_increase, probability_of_improvement


def test_mean_band_brackets_the_mean():
    values = np.random.default_rng(0).normal(10, 2, size=(50, 7))
    band = mean_band(values)
    assert np.allclose(band["mean"], values.mean(0))
    assert np.all(band["low"] < band["mean"]) and np.all(band["mean"] < band["high"])
    assert np.all(band["high"] - band["low"] < 2 * band["sd"])


def test_mean_band_of_a_constant_column_is_the_mean():
    values = np.ones((5, 3))
    band = mean_band(values)
    assert np.array_equal(band["low"], band["mean"]) and np.array_equal(band["sd"], np.zeros(3))


def test_percent_increase_recovers_a_known_effect():
    r = np.random.default_rng(1)
    control = r.normal(100, 5, 200)
    treatment = r.normal(120, 5, 200)
    out = percent_increase(treatment, control)
    assert out["low"] < 20 < out["high"] and out["estimate"] == pytest.approx(20, abs=2)
    null = percent_increase(r.normal(100, 5, 200), control)
    assert null["low"] < 0 < null["high"]


def test_probability_of_improvement():
    assert probability_of_improvement([2, 3], [1, 1]) == 1.0
    assert probability_of_improvement([1, 1], [1, 1]) == 0.5
    assert probability_of_improvement([0, 2], [1]) == 0.5


@pytest.mark.parametrize("call", [
    lambda: mean_band(np.ones(5)),
    lambda: mean_band(np.ones((1, 4))),
    lambda: percent_increase([1.0, np.nan], [1.0, 2.0]),
    lambda: percent_increase([1.0, 2.0], [0.0, 0.0]),
])
def test_bad_inputs_raise(call):
    with pytest.raises(ValueError):
        call()


def test_paired_interval_is_much_narrower_when_seeds_share_their_luck():
    from replication.analysis.stats import paired_percent_increase

    r = np.random.default_rng(2)
    seed_effect = r.normal(100, 30, 40)  # large between-seed spread, shared by both methods
    control = seed_effect + r.normal(0, 1, 40)
    treatment = seed_effect * 1.05 + r.normal(0, 1, 40)
    paired = paired_percent_increase(treatment, control)
    unpaired = percent_increase(treatment, control)
    assert paired["interval"] == "paired bootstrap" and unpaired["pairing"] == "unpaired"
    assert paired["low"] > 0 and unpaired["low"] < 0 < unpaired["high"]
    assert (paired["high"] - paired["low"]) < 0.2 * (unpaired["high"] - unpaired["low"])


def test_few_runs_get_their_range_not_a_bootstrap_interval():
    from replication.analysis.stats import paired_percent_increase

    out = paired_percent_increase([11.0, 12.0, 13.0], [10.0, 10.0, 10.0])
    assert out["interval"] == "range"
    assert (out["low"], out["high"]) == pytest.approx((10.0, 30.0))


def test_pairing_uses_only_the_seeds_both_methods_have():
    import pandas as pd

    from replication.analysis.report import headline

    a = pd.DataFrame({"seed": [0, 1, 2], "apc": [0.1, 0.2, 0.3], "reward": [1.0, 2.0, 3.0]})
    b = pd.DataFrame({"seed": [0, 1, 5], "apc": [0.1, 0.2, 0.3], "reward": [1.0, 2.0, 3.0]})
    mixed = headline({"baseline": a, "coverage": b})
    assert all(r["pairs"] == 2 and r["left_out"] == {"treatment": [2], "control": [5]}
               for r in mixed)
    assert mixed[0]["estimate"] == pytest.approx(0.0)
    rows = headline({"baseline": a, "coverage": a, "uniform": a})
    assert {(r["method"], r["control"]) for r in rows} == {
        ("coverage", "baseline"), ("uniform", "baseline"), ("coverage", "uniform")}


def test_percent_increase_is_positive_when_higher_even_below_zero():
    from replication.analysis.stats import paired_percent_increase, percent_increase

    control = np.array([-200.0, -200.0, -190.0, -210.0])
    treatment = control + 50  # higher (less negative) returns
    for result in (paired_percent_increase(treatment, control), percent_increase(treatment, control)):
        assert result["estimate"] == pytest.approx(25.0) and result["low"] > 0


def test_the_studentized_interval_holds_its_level_on_skewed_data_where_the_percentile_does_not():
    """A small coverage simulation (``benchmarks/intervals.py`` runs the full one): 20 paired
    seeds of lognormal data whose true percent increase is known."""
    from replication.analysis import stats

    g, truth, held = np.random.default_rng(3), 100 * (np.exp(0.1) - 1), {"p": 0, "s": 0}
    for i in range(300):
        t, c = g.lognormal(0.1, 1, 20), g.lognormal(0, 1, 20)
        for key, interval in (("p", stats.paired_bootstrap), ("s", stats.studentized_bootstrap)):
            r = interval(t, c, resamples=500, seed=i)
            held[key] += r["low"] <= truth <= r["high"]
    assert held["s"] / 300 >= 0.91 and held["s"] >= held["p"]
