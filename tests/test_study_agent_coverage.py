"""The second study (`replication.studies.agent_coverage`): its learner, power, equivalence."""

import json

import numpy as np
import pandas as pd
import pytest
from scipy.stats import trim_mean, ttest_1samp

from replication.analysis import stats
from replication.analysis.learners import candidates
from replication.experiment.paths import FIGURES
from replication.studies import agent_coverage, publish, rows, study_spec
from replication.studies.spec import Evidence

STUDY = study_spec("agent_coverage")


def test_a_scale_with_fewer_seeds_than_the_sensitivity_grid_is_refused_by_value():
    with pytest.raises(ValueError, match="sensitivity_seeds=20 exceeds the 10 seeds"):
        STUDY.scaled({"runs": 10})


def test_the_learner_is_the_one_the_learner_search_chose():
    config = STUDY.settings.train_config("coverage")
    assert config.dqn == candidates()[agent_coverage.LEARNER]
    assert config.record_steps and config.episodes == 1000
    sidecar = json.loads((FIGURES / "learners_forest.json").read_text())
    assert sidecar["stable"] == agent_coverage.LEARNER


def test_the_committed_power_table_is_what_the_code_computes_from_the_first_study():
    first = pd.read_csv(FIGURES / "studies/cartpole/per_seed.csv")
    table = agent_coverage.power_markdown(agent_coverage.power_rows(first, 50),
                                          "figures/studies/cartpole/per_seed.csv")
    assert (FIGURES / "studies/agent_coverage/power.md").read_text() == table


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


def _evidence(n: int, effect: float) -> Evidence:
    g = np.random.default_rng(5)
    settings = STUDY.scaled({"runs": n, "sensitivity_seeds": n, "permutations": 2000,
                             "resamples": 500})
    seeds = list(settings.seeds)
    per_seed = {m: pd.DataFrame({e.key: 100 + shift + g.normal(0, 5, n) for e in STUDY.endpoints},
                                index=pd.Index(seeds, name="seed"))
                for m, shift in (("baseline", 0.0), ("coverage", effect), ("uniform", effect))}
    grid = pd.DataFrame([{"method": m, "seed": s, "setting": "ours", "cell_size": 2.0,
                          "apc": 0.3 + g.normal(0, 0.01)} for m in ("coverage", "baseline")
                         for s in seeds])
    return Evidence(STUDY, settings, per_seed, {"sensitivity": grid}, {})


def test_only_the_reward_row_of_the_papers_comparison_holds_the_papers_number():
    found = rows.rows(_evidence(12, 20.0))
    assert [(r.endpoint, r.method, r.control) for r in found if r.paper] == [
        ("reward", "coverage", "baseline")]
    by = {(r.endpoint, r.control): r.sign for r in found if r.method == "coverage"}
    assert by[("reward", "baseline")] == "sign replicates"
    assert by[("reward", "uniform")] == "sign not established"


def test_equal_methods_are_shown_equivalent_and_the_plain_text_bounds_what_the_rrt_adds():
    evidence = _evidence(30, 0.0)
    evidence.per_seed["coverage"] = evidence.per_seed["uniform"].copy()
    eq = rows.equivalence_rows(evidence)
    assert [r.endpoint for r in eq] == list(agent_coverage.EQUIVALENCE_MARGIN)
    assert all(r.shown and r.kind == "equivalence" and 0 <= r.power <= 1 for r in eq)
    said = publish.report(evidence).texts["plain"]
    assert said.startswith("**Smoke scale, not evidence**") and "on 3 of 3 endpoints" in said
    assert "Over uniform starts in the same box the RRT adds no coverage" in said
    assert f"at most {eq[0].high:+.1f} % on occupied cells" in said
