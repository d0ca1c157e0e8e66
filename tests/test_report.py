"""The reproduction report compares fresh headline numbers with the committed ones."""

from replication.analysis.render import headline_markdown
from replication.tools.reproduction import compare_headlines, reproduction_markdown


def row(method, metric, estimate, low, high):
    return {"method": method, "metric": metric, "estimate": estimate, "low": low, "high": high,
            "probability_of_improvement": 0.5, "treatment_mean": 1.0, "control_mean": 1.0,
            "n_treatment": 5, "n_control": 5}


def test_a_number_outside_the_committed_interval_is_flagged():
    committed = {"reference": [row("coverage", "apc", 10, 5, 15), row("coverage", "reward", 0, -5, 5)],
                 "per-batch": [row("coverage", "apc", 3, 1, 5), row("coverage", "reward", 0, -5, 5)]}
    fresh = {"reference": [row("coverage", "apc", 12, 8, 16), row("coverage", "reward", 20, 15, 25)],
             "per-batch": [row("coverage", "apc", 3, 1, 5), row("coverage", "reward", 20, 15, 25)],
             }
    rows = compare_headlines(committed, fresh)
    verdict = {(r["metric"], r["mode"]): r["agrees"] for r in rows}
    assert verdict == {("apc", "reference"): True, ("reward", "—"): False,
                       ("apc", "per-batch"): True}
    text = reproduction_markdown({"cartpole": rows}, "0" * 40)
    assert {r["comparison"] for r in rows} == {"coverage vs baseline"}
    assert text.count("**DIFFERS**") == 2  # the legend and the reward row


def test_nothing_committed_means_new():
    rows = compare_headlines({}, {"reference": [row("uniform", "apc", 1, 0, 2)]})
    assert rows[0]["agrees"] is None


def test_headline_markdown_has_a_paper_column_only_when_given():
    tables = {"reference": [row("coverage", "apc", 1, 0, 2)]}
    assert "paper" not in headline_markdown(tables, "note")
    assert "| +19.5 % |" in headline_markdown(tables, "note", paper={"apc": 19.5, "reward": 1})


def test_verdicts_follow_the_intervals():
    from replication.analysis.render import headline_verdict as verdict

    assert "higher" in verdict(row("coverage", "apc", 5, 1, 9))
    assert "no difference established" in verdict(row("coverage", "reward", 5, -1, 9))
    assert "lower" in verdict(row("uniform", "reward", -5, -9, -1))
    assert "no verdict" in verdict({**row("uniform", "reward", -5, -9, -1), "interval": "range"})


def test_a_map_most_states_fall_outside_of_gives_no_verdict():
    from replication.analysis.report import flag_outside
    from replication.analysis.render import headline_verdict as verdict

    tables = {"reference, default map": [{**row("coverage", "apc", -50, -52, -48), "control": "baseline"}]}
    outside = [{"reference": "default", "method": "coverage", "mean share outside": 0.95},
               {"reference": "default", "method": "baseline", "mean share outside": 0.5}]
    flagged = flag_outside(tables, outside)["reference, default map"][0]
    assert flagged["outside"] == 0.95
    assert "not interpretable" in verdict({**flagged, "mode": "reference, default map"})


def test_start_drift_reports_the_shortening_of_episodes_and_where_the_starts_went():
    import numpy as np
    import pandas as pd
    import pytest

    from replication.analysis.report import start_drift

    run = pd.DataFrame({"seed": 0, "episode": np.arange(1, 11), "length": [100] * 2 + [50] * 6 + [3, 10],
                        "start_x": [-0.5] * 8 + [0.4, 0.6], "start_a": [0.0] * 8 + [-3.0, 3.0]})
    rows = start_drift({"coverage": pd.concat([run, run.assign(seed=1)])}, ("x", "a"), angles=("a",))
    assert rows == [{"method": "coverage", "runs": 2, "episodes per run": 10.0,
                     "length, first 20%": 100.0, "length, last 20%": 6.5,
                     "share <= 5 steps, last 20%": 0.5, "start x, last 20%": 0.5,
                     "abs start a, last 20%": 3.0}]
    with pytest.raises(ValueError, match="fraction"):
        start_drift({"coverage": run}, ("x",), fraction=0.9)
    with pytest.raises(ValueError, match="angles"):
        start_drift({"coverage": run}, ("x",), angles=("a",))


def test_numbers_committed_under_another_definition_are_shown_not_compared():
    committed = {"reference": [row("coverage", "apc", 10, 5, 15)]}
    fresh = {"reference": [row("coverage", "apc", 40, 35, 45)]}
    assert compare_headlines(committed, fresh)[0]["agrees"] is False
    rows = compare_headlines(committed, fresh, same_definition=False)
    assert rows[0]["agrees"] is None and rows[0]["other_definition"]
    text = reproduction_markdown({"highway": rows}, "0" * 40)
    assert "| +10.0 % [+5.0, +15.0] | +40.0 % [+35.0, +45.0] | *other definition* |" in text
    assert text.count("**DIFFERS**") == 1  # the legend only
