"""Tests of the per-seed learning metrics (`replication.analysis.learning`)."""

import numpy as np
import pandas as pd
import pytest

from replication.analysis.learning import greedy_curve, seed_metrics


def _episodes(returns, lengths):
    return pd.DataFrame({"seed": 0, "episode": np.arange(1, len(returns) + 1),
                         "return": returns, "steps": np.cumsum(lengths)})


def _greedy(points):
    """points: (episode, steps, mean return) per snapshot, two evaluation episodes each."""
    rows = [{"seed": 0, "episode": e, "steps": t, "eval": j, "return": r + (1 if j else -1)}
            for e, t, r in points for j in range(2)]
    return pd.DataFrame(rows)


def test_reward_is_the_mean_of_the_last_episodes_and_auc_train_of_all():
    m = seed_metrics(_episodes(np.arange(10.0), [5] * 10), None, last=3)
    assert m.loc[0, "reward"] == 8.0 and m.loc[0, "auc_train"] == 4.5
    assert np.isnan(m.loc[0, "greedy_final"]) and m.loc[0, "steps"] == 50


def test_greedy_auc_integrates_over_the_chosen_axis():
    # snapshots evenly spaced in episodes but not in steps: the two areas differ
    greedy = _greedy([(10, 100, 0.0), (20, 1000, 10.0), (30, 1100, 10.0)])
    episodes = _episodes(np.zeros(30), [1] * 30)
    by_episode = seed_metrics(episodes, greedy, axis="episode").loc[0]
    by_steps = seed_metrics(episodes, greedy, axis="steps").loc[0]
    assert by_episode["auc_greedy"] == pytest.approx((5 * 10 + 10 * 10) / 20)
    assert by_steps["auc_greedy"] == pytest.approx((5 * 900 + 10 * 100) / 1000)
    assert by_episode["greedy_final"] == by_steps["greedy_final"] == 10.0


def test_greedy_curve_keeps_the_points_every_run_has_on_its_axis():
    a = _greedy([(10, 100, 1.0), (20, 200, 2.0)])
    b = _greedy([(30, 100, 3.0)]).assign(seed=1)  # another run: other episodes, one step point
    x, y = greedy_curve(pd.concat([a, b]), "steps")
    assert x.tolist() == [100] and y.tolist() == [[1.0], [3.0]]
    x, _ = greedy_curve(a, "episode")
    assert x.tolist() == [10, 20]
    with pytest.raises(ValueError, match="axis must be one of"):
        greedy_curve(a, "time")


def _effect(learner, low, high):
    return {"learner": learner, "method": "coverage", "control": "baseline", "metric": "reward",
            "estimate": (low + high) / 2, "low": low, "high": high, "interval": "paired bootstrap",
            "n_treatment": 20, "n_control": 20}


def test_claim_summary_reports_a_learner_that_never_learned_apart_and_does_not_count_it():
    from replication.analysis.render import learners_summary as claim_summary

    rows = [_effect("classic", -10.0, 5.0), _effect("target 100", 2.0, 9.0)]
    counted = claim_summary(rows)
    assert "holds (a paired 95 % interval above zero) under: target 100" in counted
    apart = claim_summary(rows, {"classic": True, "target 100": False})
    assert "holds under none" in apart and "Not counted: target 100" in apart


def test_learned_by_learner_needs_one_method_above_the_random_policy():
    import pandas as pd

    from replication.analysis.learning import learned_by_learner

    frame = lambda v: pd.DataFrame({"greedy_final": v})  # noqa: E731
    metrics = {"good": {"baseline": frame([200.0, 210, 190, 205]), "coverage": frame([9.0] * 4)},
               "flat": {"baseline": frame([9.0, 10, 9, 10]), "coverage": frame([10.0, 9, 10, 9])}}
    assert learned_by_learner(metrics, [20.0, 22.0]) == {"good": True, "flat": False}
