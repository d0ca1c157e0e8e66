"""Tests of replication.stats."""

import numpy as np
import pytest

from replication.stats import mean_band, percent_increase, probability_of_improvement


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
