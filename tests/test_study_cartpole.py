"""The first study (`replication.studies.cartpole`) and the statistics of its table."""

import itertools

import numpy as np
import pandas as pd
import pytest

from replication.analysis import effects, render, stats
from replication.analysis.endpoints import greedy_endpoints
from replication.coverage import lattice_cells
from replication.experiment.paths import FIGURES
from replication.studies import cartpole, publish, rows, study_spec
from replication.studies.spec import Evidence


def test_sign_flip_test_equals_an_exact_enumeration_at_small_n():
    d = np.array([0.3, -0.1, 0.7, 0.2, -0.4, 0.9, 0.15])
    sums = [abs(sum(s * x for s, x in zip(signs, d)))
            for signs in itertools.product((-1, 1), repeat=len(d))]
    exact = np.mean(np.array(sums) >= abs(d.sum()) - 1e-12)
    out = stats.sign_flip_test(d)
    assert out["method"] == "exact sign-flip" and out["p"] == pytest.approx(exact, abs=1e-15)


def test_sign_flip_monte_carlo_agrees_with_exact_and_is_never_zero():
    d = np.random.default_rng(0).normal(0.2, 1.0, 14)
    exact = stats.sign_flip_test(d)["p"]
    mc = stats.sign_flip_test(d, resamples=10_000, seed=1)
    assert mc["method"].startswith("Monte Carlo") and abs(mc["p"] - exact) < 0.02
    assert stats.sign_flip_test(np.full(40, 5.0), resamples=1000)["p"] == pytest.approx(1 / 1001)


def test_holm_matches_a_worked_example_and_keeps_order():
    assert stats.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert stats.holm([0.9, 0.8]) == pytest.approx([1.0, 1.0])  # 2 x 0.8 caps at 1
    with pytest.raises(ValueError, match="p-values"):
        stats.holm([1.5])


def test_crossed_bootstrap_is_wider_than_seeds_only_when_map_variance_dominates():
    g = np.random.default_rng(3)
    map_effect = g.normal(0, 0.3, (5, 1))  # each map shifts the treatment a lot
    t = 1.2 + map_effect + g.normal(0, 0.02, (5, 50))
    c = 1.0 + g.normal(0, 0.02, (5, 50))
    crossed = stats.crossed_bootstrap(t, c)
    fixed = stats.crossed_bootstrap(t, c, maps=False)
    assert crossed["estimate"] == fixed["estimate"]
    assert crossed["high"] - crossed["low"] > 3 * (fixed["high"] - fixed["low"])
    assert crossed["interval"].startswith("crossed")


@pytest.mark.parametrize("low, high, verdict_", [
    (10.0, 30.0, "consistent with the paper's magnitude"),
    (1.0, 10.0, "smaller than the paper's"),
    (-5.0, 3.0, "smaller than the paper's"),
    (25.0, 40.0, "larger than the paper's"),
    (-30.0, -2.0, "opposite sign"),
])
def test_magnitude_verdict_places_the_papers_value(low, high, verdict_):
    assert stats.magnitude_verdict(low, high, 19.5) == verdict_


def test_magnitude_verdict_for_a_negative_paper_value_mirrors():
    assert stats.magnitude_verdict(-30, -25, -19.5) == "larger than the paper's"
    assert stats.magnitude_verdict(2, 8, -19.5) == "opposite sign"


def test_normalized_score_puts_random_at_zero_and_solved_at_one():
    assert stats.normalized_score([-200, -110, -155], -200, -110) == pytest.approx([0, 1, 0.5])
    with pytest.raises(ValueError, match="differ"):
        stats.normalized_score([1.0], 3.0, 3.0)


def test_a_degenerate_interval_never_reads_as_excluding_zero():
    equal = np.full(12, 7.0)
    row = stats.paired_percent_increase(equal + 1, equal)
    assert row["interval"] == "degenerate" and row["low"] == row["high"]
    assert render.judgement(row).startswith("no interval")
    sentence = render.headline_verdict({**row, "method": "coverage", "control": "baseline",
                               "metric": "apc"})
    assert "excludes 0" not in sentence


def test_lattice_cells_counts_distinct_standardized_cells():
    states = np.array([[0.0, 0.0], [0.1, 0.1], [1.2, 0.0], [-0.1, 0.0]])
    assert lattice_cells(states, [0, 0], [1, 1], 1.0) == 3
    assert lattice_cells(states, [0, 0], [0.1, 0.1], 1.0) == 4
    with pytest.raises(ValueError, match="scale"):
        lattice_cells(states, [0, 0], [0, 1], 1.0)


def test_greedy_endpoints_choose_on_selection_episodes_and_score_on_fresh_ones():
    rows_ = []
    # checkpoint 50 looks best on its selection episodes (500) but scores 100 on fresh ones
    for episode, selection, fresh in ((50, 500, 100), (100, 480, 480), (150, 200, 200)):
        for j in range(4):
            rows_.append({"seed": 7, "episode": episode, "steps": 20 * episode, "eval": j,
                          "return": float(selection if j < 2 else fresh)})
    out = greedy_endpoints(pd.DataFrame(rows_), 2, 475.0, 100, episodes=1000)
    assert out.loc[7, "greedy_best"] == 100.0
    assert out.loc[7, "episodes_to_solve"] == 100.0  # checkpoint 50's mean is 300
    assert out.loc[7, "greedy_auc"] == pytest.approx((300 + 480) / 2)
    assert out.loc[7, "solved"] and out.loc[7, "steps_to_solve"] == 2000
    never = greedy_endpoints(pd.DataFrame([{**r, "return": 10.0} for r in rows_]), 2, 475.0,
                             100, episodes=1000)
    assert never.loc[7, "episodes_to_solve"] == 1000 and not never.loc[7, "solved"]
    assert never.loc[7, "steps_to_solve"] == 3000  # censored at the last checkpoint


@pytest.mark.parametrize("estimate, p, better, said", [
    (5.0, 0.01, True, "sign replicates"), (-5.0, 0.01, True, "opposite sign established"),
    (5.0, 0.2, True, "sign not established"), (-5.0, 0.01, False, "sign replicates"),
])
def test_sign_verdict(estimate, p, better, said):
    assert effects.sign_verdict(estimate, p, better) == said


STUDY = study_spec("cartpole")


def _evidence(n: int, effect: float, solved: int = 12) -> Evidence:
    g = np.random.default_rng(5)
    settings = STUDY.scaled({"runs": n, "map_seeds": 2, "permutations": 2000, "resamples": 500})
    seeds = list(settings.seeds)
    per_seed, maps = {}, {}
    for m, shift in (("baseline", 0.0), ("coverage", effect), ("uniform", effect)):
        frame = pd.DataFrame({e.key: 100 + shift + g.normal(0, 5, n) for e in STUDY.endpoints
                              if e.value is not None}, index=pd.Index(seeds, name="seed"))
        frame["solved"] = np.arange(n) < (solved if m == "baseline" else n)
        per_seed[m] = frame
        maps[m] = pd.DataFrame(0.3 + shift / 100 + g.normal(0, 0.02, (2, n)), columns=seeds)
    frames = {"balanced": {pair: {m: maps[m] for m in pair} for pair in STUDY.comparisons}}
    return Evidence(STUDY, settings, per_seed, frames, {})


def test_the_balanced_maps_are_crossed_and_more_episodes_to_475_is_worse():
    found = rows.rows(_evidence(12, 20.0))
    cov = {r.endpoint: r for r in found if r.control == "baseline"}
    assert cov["reward"].sign == "sign replicates"
    assert cov["episodes_to_solve"].sign == "opposite sign established"  # more is worse
    assert cov["reward"].paper == cartpole.PAPER["reward"] and cov["lattice"].paper is None
    assert cov["apc_balanced"].maps == 2 and cov["reward"].maps == 1
    assert cov["apc_balanced"].interval.startswith("crossed")


def test_the_table_counts_the_censored_runs_and_the_summary_both_signs():
    done = publish.report(_evidence(12, 20.0, solved=3))
    assert "baseline: 9 of 12 runs never reached it, coverage: 0 of 12" in done.texts["table"]
    said = done.texts["summary"]
    assert "Claim 1" in said and "exploratory" in said
    # more episodes to 475 is worse: an established sign the other way, named
    assert "coverage vs baseline: better on 3 of 4 endpoints, worse on 1 (episodes to the " in said
    assert "coverage vs uniform: better on 0 of 3 endpoints" in said


def test_the_paper_is_compared_on_its_own_measure_in_both_readings_and_the_deviation_named():
    done = publish.report(_evidence(12, 20.0))
    by = {(r.endpoint, r.control): r for r in done.rows}
    assert by[("apc_balanced", "baseline")].paper is None  # not compared: named as a deviation
    assert by[("apc_per_batch", "baseline")].paper == cartpole.PAPER["apc"]
    assert STUDY.endpoint("apc_balanced").paper == cartpole.PAPER["apc"]  # as declared
    line = next(l for l in done.texts["table"].splitlines()
                if "per-batch" in l and "vs baseline" in l)
    assert "our 95 % CI" in line and "read as +19.5 pp, our difference's CI" in line
    assert "Deviation from the study as declared: *APC, reference mode, balanced maps*" in \
        done.texts["table"]


def test_the_fixed_study_uses_fresh_seeds():
    assert not set(cartpole.SEEDS) & set(cartpole.EXPLORATORY_SEEDS)
    assert len(cartpole.SEEDS) >= 50
    assert STUDY.settings.train_config("coverage").episodes == 1000
    with pytest.raises(ValueError, match="lattice_primary"):
        STUDY.scaled({"lattice_primary": 0.3})
    with pytest.raises(ValueError, match="has no endpoint 'nope'"):
        STUDY.endpoint("nope")
    assert STUDY.scaled({"runs": 10}).seeds == cartpole.SEEDS[:10]
    assert STUDY.scaled({"map_seeds": 7}).map_seeds == tuple(range(7))


def test_the_plain_verdict_says_what_the_rows_say_in_words():
    said = publish.report(_evidence(12, 20.0)).texts["plain"]
    assert "Coverage maximization raises APC" in said.split("\n\n", 1)[1]
    assert "but not over uniform starts in the same box" in said  # uniform = coverage here
    assert "+42.3 % reward claim replicates in sign" in said
    flat = publish.report(_evidence(12, 0.0)).texts["plain"]
    assert "does not raise APC" in flat


def test_both_runs_of_the_first_study_are_rebuilt_from_their_committed_tables():
    from replication.studies.history import both_runs, table_rows

    here = FIGURES / "studies/cartpole"
    first, rerun = (here / "first_run.md").read_text(), (here / "table.md").read_text()
    assert (here / "runs.md").read_text() == both_runs(first, rerun)
    assert len(table_rows(first)) == len(table_rows(rerun)) == 14
    changed = rerun.replace("| sign replicates", "| sign not established", 1)
    assert "13 of 14 sign labels held" in both_runs(first, changed)


def test_the_first_runs_table_is_the_one_committed_at_its_commit():
    import subprocess

    from replication.experiment.paths import REPO
    from replication.studies.history import FIRST_RUN

    shown = subprocess.run(["git", "show", f"{FIRST_RUN}:figures/verdict.md"], cwd=REPO,
                           capture_output=True, text=True)
    if shown.returncode != 0:
        pytest.skip(f"commit {FIRST_RUN} is not in this clone ({shown.stderr.strip()})")
    assert (FIGURES / "studies/cartpole/first_run.md").read_text() == shown.stdout
