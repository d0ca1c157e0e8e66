"""Figure functions: panels follow the data they are given."""

from dataclasses import replace

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd
import pytest

from replication.analysis import plots
from replication.experiment.results import RunTables


def _runs(modes):
    seeds, batches = range(3), (10, 20)
    coverage = pd.DataFrame([{"mode": mode, "cell_size": 2.0, "seed": s, "episode": e,
                              "apc": 0.1 * s + 0.01 * e} for mode in modes for s in seeds for e in batches])
    episodes = pd.DataFrame([{"seed": s, "episode": e, "return": float(s + e), "steps": 10 * e}
                             for s in seeds for e in range(1, 21)])
    return {m: RunTables(episodes=episodes, states=pd.DataFrame(), coverage=coverage)
            for m in ("baseline", "coverage")}


@pytest.mark.parametrize("modes, titles", [
    (("reference", "per-batch"), ["(a) APC, reference", "(b) APC, per-batch",
                                  "(c) reward: training return"]),
    (("reference",), ["(a) APC, reference", "(b) reward: training return"]),
])
def test_figure_apc_reward_has_a_panel_per_measured_mode_then_the_reward(modes, titles):
    fig = plots.figure_apc_reward(_runs(modes), cell_size=2.0)
    assert [ax.get_title()[:len(t)] for ax, t in zip(fig.axes, titles)] == titles
    assert len(fig.axes) == len(titles)
    lines = fig.axes[0].get_lines()
    assert lines and np.isfinite(lines[0].get_ydata()).all()
    assert fig.axes[0].get_ylabel() == "APC [%]" and lines[0].get_ydata().max() > 1  # in percent
    assert fig.axes[-1].get_ylabel() == "training return"


def test_the_dashed_spread_never_leaves_what_the_runs_scored():
    import matplotlib.pyplot as plt

    runs = np.array([[0.0, 500.0], [0.0, 500.0], [0.0, 10.0], [480.0, 500.0]])  # CartPole-like
    ax = plots.plot_band(plt.figure().gca(), np.array([1, 2]), runs, "m")
    dashed = [line.get_ydata() for line in ax.get_lines() if line.get_linestyle() == "--"]
    assert len(dashed) == 2 and all(((d >= runs.min(0)) & (d <= runs.max(0))).all() for d in dashed)


def test_figure_apc_reward_refuses_runs_without_apc():
    runs = {m: replace(t, coverage=t.coverage.iloc[0:0]) for m, t in _runs(("reference",)).items()}
    with pytest.raises(ValueError, match="at least one APC mode"):
        plots.figure_apc_reward(runs, cell_size=2.0)


def test_the_verdict_plot_says_fewer_is_better_where_a_row_counts_episodes_to_a_level():
    from dataclasses import replace

    from replication.analysis.effects import Effect

    base = Effect(study="toy", family="reward", endpoint="e", name="", question="", method="coverage",
                  control="baseline", unit="episodes", higher_is_better=True, paper=None,
                  estimate=-50.0, low=-60.0, high=-40.0, interval="percentile", difference=0.0,
                  difference_low=0.0, difference_high=0.0, treatment_mean=1.0, control_mean=1.0,
                  seeds=10, maps=1, p=0.5, test="t", p_holm=0.5, sign="sign not established",
                  magnitude=None, confirmatory=False)
    rows = [replace(base, name="episodes to 475", higher_is_better=False),
            replace(base, name="training return", estimate=5.0, low=-1.0, high=9.0)]
    fig = plots.figure_verdict(rows, (("reward", "reward"),))
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert labels == ["episodes to 475 (fewer is better)\ncoverage vs baseline",
                      "training return\ncoverage vs baseline"]
    notes = [t.get_text() for t in ax.texts]
    assert notes == ["fewer is better"]  # one arrow, on the row where fewer is better


def test_the_apc_and_reward_figure_has_one_legend_off_the_panels_naming_shading_and_dashes():
    fig = plots.figure_apc_reward(_runs(("reference",)), cell_size=2.0)
    assert all(ax.get_legend() is None for ax in fig.axes)
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels == ["baseline (n=3)", "coverage (n=3)",
                      "95 % bootstrap CI of the mean (shaded)", "25th-75th percentile of runs (dashed)"]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    panels_bottom = min(ax.get_tightbbox(renderer).y0 for ax in fig.axes)  # tick labels included
    assert legend.get_window_extent(renderer).y1 <= panels_bottom  # below every panel


def test_start_histograms_have_units_on_their_axes_and_a_colorbar_for_the_counts():
    episodes = pd.DataFrame({"seed": [0] * 4, "episode": [1, 2, 3, 4], "start_x": [0.0, 1, -1, 2],
                             "start_theta": [0.0, 0.1, -0.1, 0.05], "explored": [1.0, 0, 1, 0]})
    fig = plots.figure_starts({"coverage": episodes}, ("x", "theta"), (-2.4, -0.2), (2.4, 0.2))
    ax = fig.axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("cart position x [m]", "pole angle θ [rad]")
    assert [a.get_ylabel() for a in fig.axes if a.get_ylabel() == "starts per bin"]
    assert plots.axis_label("v2_dx") == "v2_dx: gap to the ego [m]"


def test_methods_that_always_explore_stay_visible_where_their_shares_coincide():
    always = pd.DataFrame({"seed": [0] * 4, "episode": [1, 2, 3, 4], "start_x": [0.0, 1, -1, 2],
                           "start_theta": [0.0, 0.1, -0.1, 0.05], "explored": [1.0] * 4})
    fig = plots.figure_starts({"uniform": always, "dessca": always.copy()}, ("x", "theta"),
                              (-2.4, -0.2), (2.4, 0.2))
    share = next(ax for ax in fig.axes if ax.get_title() == "share of exploring starts")
    lines = {line.get_label(): line for line in share.get_lines()}
    assert set(lines) == {"uniform", "dessca"}
    assert np.array_equal(lines["uniform"].get_ydata(), lines["dessca"].get_ydata())
    styles = {(line.get_linestyle(), line.get_linewidth()) for line in lines.values()}
    assert len(styles) == 2  # the same values, drawn so both show
    assert lines["uniform"].get_linewidth() > lines["dessca"].get_linewidth()  # under, wider
    legend = {t.get_text() for t in share.get_legend().get_texts()}
    assert legend == {"uniform", "dessca"}


@pytest.mark.parametrize("panels", [1, 3, 7])
def test_greedy_curves_have_one_legend_below_the_panels_and_each_panels_n_in_its_title(panels):
    rng = np.random.default_rng(0)
    x = np.arange(1, 11) * 50.0
    curves = {f"learner {i}": {"baseline": (x, rng.normal(size=(3 + i, 10))),
                               "coverage": (x, rng.normal(size=(3 + i, 10)))}
              for i in range(panels)}
    curves["learner 0"]["coverage"] = (x, rng.normal(size=(5, 10)))  # unequal n, named apart
    fig = plots.figure_greedy_curves(curves)
    drawn = [ax for ax in fig.axes if ax.axison]
    assert all(ax.get_legend() is None for ax in drawn)
    assert drawn[0].get_title() == "learner 0 (baseline n=3, coverage n=5)"
    assert all(ax.get_title() == f"learner {i} (n={3 + i} per method)"
               for i, ax in enumerate(drawn) if i)
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == [
        "baseline", "coverage", "95 % bootstrap CI of the mean (shaded)", "25th-75th percentile of runs (dashed)"]
    colours = {line.get_label(): line.get_color() for line in legend.get_lines()}
    for ax in drawn:  # a method has the legend's colour in every panel
        means = [line for line in ax.get_lines() if line.get_linestyle() == "-"]
        assert [line.get_color() for line in means] == [colours["baseline"], colours["coverage"]]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    panels_bottom = min(ax.get_tightbbox(renderer).y0 for ax in drawn)
    assert legend.get_window_extent(renderer).y1 <= panels_bottom
