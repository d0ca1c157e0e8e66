"""The second protocol: fixed before its runs, its statistics, its table."""

import json

import numpy as np
import pandas as pd
import pytest
from scipy.stats import trim_mean, ttest_1samp

from replication import protocol, protocol2
from replication.analysis import power, render, stats, verdict2
from replication.analysis.learners import TUNING_SEEDS, candidates
from replication.experiment.paths import FIGURES, NOTEBOOKS


def test_the_fixed_protocol_uses_seeds_no_earlier_study_used():
    assert protocol2.PROTOCOL2.confirmatory and len(protocol2.SEEDS) == 50
    used = (set(protocol.CONFIRMATORY_SEEDS) | set(protocol.EXPLORATORY_SEEDS)
            | set(TUNING_SEEDS))
    assert not set(protocol2.SEEDS) & used
    assert not protocol2.PROTOCOL2.scaled(seeds=protocol2.SEEDS[:10], sensitivity_seeds=10).confirmatory
    with pytest.raises(ValueError, match="sensitivity_seeds=20 exceeds the 10 seeds"):
        protocol2.PROTOCOL2.scaled(seeds=protocol2.SEEDS[:10])


def test_the_learner_is_the_one_the_learner_search_chose():
    config = protocol2.PROTOCOL2.train_config("coverage")
    assert config.dqn == candidates()[protocol2.LEARNER]
    assert config.record_steps and config.episodes == 1000
    sidecar = json.loads((FIGURES / "learners_forest.json").read_text())
    assert sidecar["stable"] == protocol2.LEARNER


def test_the_notebooks_defaults_are_the_fixed_protocol():
    from replication.experiment.confirmatory2 import notebook_protocol2
    from replication.tools.notebook import _literal_defaults, _parameters_cell

    defaults = _literal_defaults(_parameters_cell("06_agent_coverage"))
    assert notebook_protocol2(defaults) == protocol2.PROTOCOL2
    small = {**defaults, "runs": 10, "sensitivity_seeds": 10}
    assert notebook_protocol2(small).seeds == protocol2.SEEDS[:10]


def test_the_notebook_redefines_no_endpoint_seed_or_paper_number():
    cells = json.loads((NOTEBOOKS / "06_agent_coverage.ipynb").read_text())["cells"]
    code = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    for e in protocol2.ENDPOINTS:
        assert f'"{e.key}"' not in code
    assert "range(200" not in code and "19.5" not in code and "42.3" not in code


def test_the_committed_power_table_is_what_the_code_computes_from_the_first_study():
    first = pd.read_csv(FIGURES / "verdict_per_seed.csv")
    table = render.power_markdown(power.power_rows(first, 50), "figures/verdict_per_seed.csv")
    assert (FIGURES / "protocol2_power.md").read_text() == table


def test_the_minimum_detectable_effect_is_detected_with_the_stated_power():
    g = np.random.default_rng(0)
    sd, n, alpha = 3.0, 50, 0.05 / 6
    mde = stats.minimum_detectable_effect(sd, n, alpha, 0.8)
    draws = g.normal(mde, sd, (4000, n))
    rejected = ttest_1samp(draws, 0.0, axis=1).pvalue < alpha
    assert rejected.mean() == pytest.approx(0.8, abs=0.03)
    assert stats.minimum_detectable_effect(sd, 4 * n, alpha) < mde
    with pytest.raises(ValueError, match="n >= 2"):
        stats.minimum_detectable_effect(sd, 1, alpha)


def test_equivalence_needs_the_whole_interval_inside_the_margin():
    g = np.random.default_rng(1)
    control = 100 + g.normal(0, 5, 50)
    same = control + g.normal(0, 1, 50)
    assert stats.equivalence(same, control, 5.0, 0.05, tests=3)["equivalent"]
    shifted = same + 8.0
    out = stats.equivalence(shifted, control, 5.0, 0.05, tests=3)
    assert not out["equivalent"] and out["confidence"] == pytest.approx(1 - 0.1 / 3)
    noisy = control + g.normal(0, 30, 50)
    assert not stats.equivalence(noisy, control, 5.0, 0.05)["equivalent"]


def test_iqm_is_the_mean_of_the_middle_half_as_rliable_defines_it():
    scores = np.array([0.0, 1, 2, 3, 4, 5, 6, 100])
    assert stats.iqm(scores) == pytest.approx(np.mean([2, 3, 4, 5]))
    assert stats.iqm(scores) == trim_mean(scores, 0.25)
    r = stats.iqm_interval(np.arange(20.0), resamples=500)
    assert r["low"] <= r["estimate"] <= r["high"]
    assert stats.performance_profile([1.0, 2, 3, 4], [0, 2.5, 5]).tolist() == [1.0, 0.5, 0.0]


def _study(n: int, effect: float):
    g = np.random.default_rng(5)
    seeds = list(range(200, 200 + n))
    per_seed = {m: pd.DataFrame({e.key: 100 + shift + g.normal(0, 5, n)
                                 for e in protocol2.ENDPOINTS}, index=pd.Index(seeds, name="seed"))
                for m, shift in (("baseline", 0.0), ("coverage", effect), ("uniform", effect))}
    return per_seed, protocol2.PROTOCOL2.scaled(seeds=tuple(seeds), permutations=2000,
                                                 resamples=500, sensitivity_seeds=10)


def test_rows_are_every_endpoint_times_three_comparisons_holm_within_families():
    per_seed, p = _study(12, 20.0)
    rows = verdict2.rows(per_seed, p)
    assert [(r.endpoint, (r.method, r.control)) for r in rows] == [
        (e.key, pair) for e in protocol2.ENDPOINTS for pair in protocol2.COMPARISONS]
    for family in protocol2.FAMILIES:
        members = [r for r in rows if r.claim == family]
        assert [r.p_holm for r in members] == pytest.approx(
            list(stats.holm([r.p for r in members])))
    with_paper = [(r.endpoint, r.method, r.control) for r in rows if r.paper]
    assert with_paper == [("reward", "coverage", "baseline")]
    by = {(r.endpoint, r.control): r.sign for r in rows if r.method == "coverage"}
    assert by[("reward", "baseline")] == "sign replicates"
    assert by[("reward", "uniform")] == "sign not established"
    assert all(not r.confirmatory for r in rows)


def test_equal_methods_are_shown_equivalent_and_the_plain_text_says_so():
    per_seed, p = _study(30, 0.0)
    per_seed["coverage"] = per_seed["uniform"].copy()
    eq = verdict2.equivalence_rows(per_seed, p)
    assert [r.endpoint for r in eq] == list(protocol2.EQUIVALENCE_MARGIN)
    assert all(r.equivalent for r in eq)
    said = render.protocol2_plain(verdict2.rows(per_seed, p), eq)
    assert said.startswith("(Exploratory rows.)") and "on 3 of 3 endpoints" in said
    assert "Uniform starts over the same box do as well" in said


def test_the_committed_table_is_rebuilt_from_the_committed_evidence_byte_for_byte():
    from replication.analysis import evidence

    table, said = evidence.rebuild2(FIGURES)
    assert table == (FIGURES / "protocol2.md").read_text()
    assert said == (FIGURES / "protocol2_plain.md").read_text()


def test_the_committed_runs_are_the_fixed_protocol_at_the_codes_config_hashes():
    rows = json.loads((FIGURES / "protocol2_rows.json").read_text())
    assert rows["confirmatory"] and all(r["confirmatory"] for r in rows["rows"])
    assert rows["train_config_hashes"] == {m: protocol2.PROTOCOL2.train_config(m).hash
                                           for m in protocol2.METHODS}
    per_seed = pd.read_csv(FIGURES / "protocol2_per_seed.csv")
    assert sorted(per_seed["seed"].unique()) == list(protocol2.SEEDS)
    assert per_seed.groupby("method").size().to_dict() == {m: 50 for m in protocol2.METHODS}
