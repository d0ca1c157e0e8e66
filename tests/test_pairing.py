"""Comparisons pair the seeds both methods measured, say which were left out, and never raise
after training (the rule for small runs: run to the end, or be refused before training)."""

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import replication.experiment.engine as engine
from replication.experiment.results import load
from replication.experiment.config import CoverageConfig, TrainConfig
from replication.dqn import DQNConfig
from replication.analysis.learning import learning_effects
from replication.analysis.render import effect_verdict
from replication.analysis.render import headline_markdown
from replication.analysis.render import headline_verdict as verdict
from replication.analysis.report import headline, headline_tables
from replication.analysis.stats import paired_effect


def finals(apc, reward):
    return pd.DataFrame({"seed": range(len(apc)), "apc": apc, "reward": reward})


def test_pairs_are_the_seeds_both_measured_and_the_others_are_named():
    rows = headline({"coverage": finals([0.5, 0.6, np.nan], [10.0, 20.0, 30.0]),
                     "baseline": finals([0.4, 0.5, 0.6], [10.0, 10.0, 10.0])},
                    (("coverage", "baseline"),))
    apc, reward = rows
    assert apc["pairs"] == 2 and apc["left_out"] == {"treatment": [2]}
    assert apc["treatment_mean"] == pytest.approx(0.55) and apc["control_mean"] == pytest.approx(0.45)
    assert reward["pairs"] == 3 and reward["left_out"] == {}
    sentence = verdict(apc)
    assert "2 paired runs" in sentence and "coverage lacks 2" in sentence
    assert "baseline lacks" not in sentence and "no batch large enough" in sentence
    assert "left out" not in verdict(reward)


def test_a_left_out_seed_names_the_method_that_lacks_it():
    rows = headline({"coverage": finals([0.5, 0.6], [1.0, 2.0]),
                     "baseline": finals([np.nan, 0.5], [1.0, 1.0])}, (("coverage", "baseline"),))
    assert rows[0]["left_out"] == {"control": [0]}
    assert "baseline lacks 0" in verdict(rows[0]) and "1 paired run," in verdict(rows[0])


def test_no_shared_seed_gives_no_number_and_no_verdict():
    rows = headline({"coverage": finals([np.nan, np.nan], [1.0, 2.0]),
                     "baseline": finals([0.4, 0.5], [1.0, 1.0])}, (("coverage", "baseline"),))
    apc = rows[0]
    assert apc["interval"] == "none" and apc["estimate"] is None and apc["pairs"] == 0
    assert "no number" in verdict(apc) and "no verdict" in verdict(apc)
    text = headline_markdown({"per-batch": rows}, "note")
    assert "no seed measured by both" in text and "nan" not in text.lower()


def test_a_zero_control_mean_gives_no_number():
    out = paired_effect(pd.Series([1.0, 2.0]), pd.Series([0.0, 0.0]))
    assert out["interval"] == "none" and out["why"] == "the control's mean is 0"


def test_learning_effects_pair_shared_seeds_instead_of_refusing():
    metrics = {"coverage": pd.DataFrame({"seed": [0, 1, 2], "greedy_final": [9.0, 10.0, np.nan]}),
               "baseline": pd.DataFrame({"seed": [1, 2, 3], "greedy_final": [5.0, 6.0, 7.0]})}
    (row,) = learning_effects(metrics, (("coverage", "baseline"),), names=("greedy_final",))
    assert row["pairs"] == 1 and row["left_out"] == {"treatment": [2, 3], "control": [0]}
    assert row["estimate"] == pytest.approx(100.0)
    assert "no verdict" in effect_verdict({**row, "learner": "x"})


TINY_DQN = DQNConfig(learning_starts=10, exploration_steps=50, buffer_size=500,
                     target_update_interval=20, hidden=(16,))


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(runs=st.integers(2, 3), k=st.integers(1, 3), batches=st.integers(1, 2),
       fit=st.integers(10, 40))
def test_a_small_sweep_and_its_headline_never_raise(tmp_path_factory, runs, k, batches, fit):
    """Small random scales through `run_sweep` and every headline table: whatever per-batch
    fits were too small to make, the tables are built and every number is finite or None."""
    root = tmp_path_factory.mktemp("sweep")
    coverage = CoverageConfig(reference_states=60, per_batch_fit_states=fit, reference="pooled",
                              pooled_methods=("baseline", "coverage"))
    configs = [TrainConfig(method=m, episodes=k * batches, k=k, states_per_batch=50, dqn=TINY_DQN,
                           eval_every=0) for m in ("baseline", "coverage")]
    seeds = list(range(runs))
    engine.run_sweep(configs, seeds, coverage=coverage, root=root, workers=1, progress=False)
    runs_by_method = {c.method: load(root, c, coverage, seeds=seeds) for c in configs}
    tables = headline_tables(runs_by_method, ("reference", "per-batch"), 2.0, last=k)
    assert tables and all(tables.values()), "no headline row to check"
    for rows in tables.values():
        for r in rows:
            assert r["interval"] == "none" or np.isfinite([r["estimate"], r["low"], r["high"]]).all()
            assert r["pairs"] + sum(map(len, r["left_out"].values())) <= runs
    headline_markdown(tables, "note")
