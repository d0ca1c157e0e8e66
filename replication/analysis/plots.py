"""Plot functions: ``plot_*`` take a matplotlib ``ax``, draw on it and return it; ``figure_*``
build one whole figure of the paper (or beyond it) from stored tables and return it."""

from __future__ import annotations

from typing import Any

import numpy as np

from replication.analysis.effects import Effect
from replication.coverage import OccupancyGrid

__all__ = ["plot_reached", "figure_reached", "plot_occupancy", "plot_embedding", "plot_band", "band_legend", "axis_label", "occupancy_legend", "plot_effects", "plot_heatmap", "plot_apc_curves",
           "plot_return_curves", "figure_apc_reward", "figure_embeddings", "figure_heldout",
           "figure_sensitivity", "figure_frames", "figure_starts", "figure_fit_size",
           "plot_forest", "figure_forest", "figure_greedy_curves", "plot_verdict", "figure_verdict", "plot_profiles", "figure_profiles",
           "figure_t_curve", "figure_free_parameters"]


def plot_occupancy(ax: Any, grid: OccupancyGrid, points: Any = None, **scatter: Any) -> Any:
    """Occupied cells of `grid` shaded, optional 2-D `points` (n, 2) on top, APC in the title."""
    counts = grid.counts()
    ax.imshow(counts > 0, origin="lower", extent=grid.extent, cmap="Greys", alpha=0.35,
              vmin=0, vmax=1.5, interpolation="nearest", aspect="auto")
    if points is not None:
        points = np.asarray(points)
        ax.scatter(points[:, 0], points[:, 1], s=scatter.pop("s", 2), **scatter)
    ax.set_title(f"APC {grid.apc:.3f} ({grid.occupied}/{grid.total} cells)", fontsize=9)
    ax.set_xlim(grid.extent[:2])
    ax.set_ylim(grid.extent[2:])
    return ax


def occupancy_legend(ax: Any, **legend: Any) -> Any:
    """A legend saying what `plot_occupancy`'s grey shading is (an occupied cell), beside the
    lines and points `ax` already labels."""
    from matplotlib.patches import Patch

    handles, labels = ax.get_legend_handles_labels()
    return ax.legend(handles=[*handles, Patch(color="0.75", label="occupied cell")],
                     fontsize=8, **legend)


def plot_embedding(ax: Any, embedding: Any, values: Any, *, vmin: float | None = None,
                   vmax: float | None = None, cmap: str = "viridis", s: float = 2) -> Any:
    """2-D embedded states (n, 2) coloured by `values` (n,); returns the scatter's ax."""
    embedding = np.asarray(embedding)
    ax.scatter(embedding[:, 0], embedding[:, 1], c=values, s=s, cmap=cmap, vmin=vmin, vmax=vmax,
               linewidths=0)
    ax.set_xticks([])
    ax.set_yticks([])
    return ax


def plot_band(ax: Any, x: Any, values: Any, label: str, color: str | None = None) -> Any:
    """Mean over runs of `values` (runs, T) against `x` (T,): a line, its 95 % bootstrap band
    (shaded) and the runs' interquartile range (dashed: the 25th and 75th percentiles, values
    some run reached, so the spread never leaves what a run can score); the legend label
    states n."""
    from replication.analysis.stats import mean_band

    values = np.asarray(values, dtype=np.float64)
    band = mean_band(values)
    line, = ax.plot(x, band["mean"], color=color, label=f"{label} (n={len(values)})",
                    marker="o" if values.shape[1] == 1 else None)  # one point: still visible
    ax.fill_between(x, band["low"], band["high"], color=line.get_color(), alpha=0.3, lw=0)
    for quantile in np.percentile(values, [25, 75], axis=0):
        ax.plot(x, quantile, color=line.get_color(), ls="--", lw=0.7)
    return ax


def band_legend(handles_of: Any, where: Any, **legend: Any) -> Any:
    """A legend on `where` (an axes or a figure) of the lines of `handles_of` (an axes drawn by
    `plot_band`, or the labelled lines themselves) and of what every band's shading and dashes
    mean."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    if hasattr(handles_of, "get_legend_handles_labels"):
        handles, labels = handles_of.get_legend_handles_labels()
    else:
        handles, labels = list(handles_of), [h.get_label() for h in handles_of]
    handles += [Patch(color="0.5", alpha=0.3, lw=0), Line2D([], [], color="0.5", ls="--", lw=0.7)]
    labels += ["95 % bootstrap CI of the mean (shaded)", "25th-75th percentile of runs (dashed)"]
    return where.legend(handles, labels, **legend)


def plot_effects(ax: Any, rows: list[dict], x: str, estimate: str, label: Any) -> Any:
    """One line with brackets ``[low, high]`` per method of `rows` (effect rows of
    `replication.analysis.report`), against ``row[x]`` on a log axis; ``label(row)`` names each line.
    Rows without a number (``interval: "none"``) are not drawn."""
    rows = [r for r in rows if r.get("interval") != "none"]
    for method in dict.fromkeys(r["method"] for r in rows):
        part = sorted((r for r in rows if r["method"] == method), key=lambda r: r[x])
        xs = np.array([r[x] for r in part], dtype=float)
        y = np.array([r[estimate] for r in part])
        err = [y - [r["low"] for r in part], np.array([r["high"] for r in part]) - y]
        ax.errorbar(xs, y, yerr=err, marker="o", capsize=3, label=label(part[0]))
    ax.axhline(0, color="grey", lw=0.5)
    ax.set_xscale("log")
    return ax


def axis_label(name: str) -> str:
    """An axis label with its unit for a start-state component named `name` (the adapters'
    names: CartPole's ``x``, ``theta``; highway's ``ego_lane``, ``v<i>_dx``, ``v<i>_lane``;
    MountainCar's and Acrobot's by their gymnasium meaning); other names as given."""
    fixed = {"x": "cart position x [m]", "theta": "pole angle θ [rad]",
             "ego_lane": "ego lane (index)", "position": "car position [m]",
             "velocity": "car velocity"}
    if name in fixed:
        return fixed[name]
    if name.endswith("_dx"):
        return f"{name}: gap to the ego [m]"
    if name.endswith("_lane"):
        return f"{name} (index)"
    if name.startswith("theta"):
        return f"{name} [rad]"
    return name


def plot_heatmap(ax: Any, values: Any, low: Any, high: Any, *, cmap: str = "viridis",
                 vmin: float | None = None, vmax: float | None = None,
                 labels: tuple[str, str] = (axis_label("x"), axis_label("theta"))) -> Any:
    """`values` (nx, ny) over the box [low, high] of (x, theta) as an image."""
    values = np.asarray(values, dtype=np.float64)
    ax.imshow(values.T, origin="lower", aspect="auto", cmap=cmap, vmin=vmin, vmax=vmax,
              extent=(low[0], high[0], low[1], high[1]), interpolation="nearest")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    return ax


# ----------------------------------------------------------------------------- paper figures


def _batch_axis(cov: Any, batch_steps: int | None) -> Any:
    """`cov` with an ``x`` column: the batch's episode, or (step batches, `batch_steps`) its
    number times `batch_steps` -- the env steps at its end (runs' episode labels differ there)."""
    if batch_steps is None:
        return cov.assign(x=cov["episode"])
    order = cov.sort_values(["seed", "episode"], kind="stable")
    return order.assign(x=(order.groupby("seed").cumcount() + 1) * batch_steps)


def plot_apc_curves(ax: Any, coverage_by_method: dict, mode: str, cell_size: float,
                    batch_steps: int | None = None) -> Any:
    """APC over episodes (or env steps: `batch_steps`, the steps per batch) in `mode` at
    `cell_size`, one band per method (runs, batches)."""
    from replication.coverage import MODES

    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}: choose one of {MODES}")
    for method, coverage in coverage_by_method.items():
        cov = coverage[(coverage["mode"] == mode) & np.isclose(coverage["cell_size"], cell_size)]
        # a batch carried into the next (too few states to fit) has no APC yet: left out
        wide = _batch_axis(cov, batch_steps).pivot(index="seed", columns="x", values="apc")
        wide = wide.dropna(axis=1)
        if wide.shape[1]:
            plot_band(ax, wide.columns.to_numpy(), 100 * wide.to_numpy(), method)
    ax.set_title(f"APC, {mode} mode, cell {cell_size}")
    ax.set_xlabel("episode" if batch_steps is None else "env step")
    ax.set_ylabel("APC [%]")
    return ax


def plot_return_curves(ax: Any, episodes_by_method: dict, window: int = 1,
                       step_bin: int | None = None) -> Any:
    """Return per episode, one band per method; each run smoothed by a `window`-episode mean.
    With `step_bin`: the mean return of the episodes each run finished in every `step_bin` env
    steps instead (step-budget runs, whose episode counts differ by method)."""
    for method, episodes in episodes_by_method.items():
        if step_bin is None:
            wide = episodes.pivot(index="seed", columns="episode", values="return")
            if window > 1:
                wide = wide.T.rolling(window, min_periods=1).mean().T
        else:
            bins = (episodes["steps"] - 1) // step_bin * step_bin + step_bin
            wide = episodes.assign(x=bins).groupby(["seed", "x"])["return"].mean().unstack("x")
        wide = wide.dropna(axis=1)  # step-budget runs: the episodes every run reached
        plot_band(ax, wide.columns.to_numpy(), wide.to_numpy(), method)
    if step_bin is None:
        ax.set_title("reward: training return per episode"
                     + (f" ({window}-episode mean)" if window > 1 else ""))
    else:
        ax.set_title(f"reward: training return, mean per {step_bin} env steps")
    ax.set_xlabel("training episode" if step_bin is None else "training env step")
    ax.set_ylabel("training return")
    band_legend(ax, ax, fontsize=8)
    return ax


def figure_apc_reward(runs: dict, cell_size: float, window: int = 1,
                      batch_steps: int | None = None):
    """The paper's Figure 3 / Figure 5: APC in each mode the runs were measured in (reference,
    per-batch) and the reward, per method. `runs`: method -> `replication.experiment.results.RunTables` (with
    coverage); `batch_steps`: step-batched runs (`TrainConfig.k_steps`), plotted over env steps."""
    import matplotlib.pyplot as plt

    coverage = {m: t.coverage for m, t in runs.items()}
    modes = [mode for mode in ("reference", "per-batch")
             if any((c["mode"] == mode).any() for c in coverage.values())]
    if not modes:
        raise ValueError("figure_apc_reward needs runs measured in at least one APC mode")
    fig, axes = plt.subplots(1, len(modes) + 1, figsize=(5 * (len(modes) + 1), 4))
    for ax, mode, letter in zip(axes, modes, "abc"):
        plot_apc_curves(ax, coverage, mode, cell_size, batch_steps)
        ax.set_title(f"({letter}) " + ax.get_title(), fontsize=10)
    plot_return_curves(axes[-1], {m: t.episodes for m, t in runs.items()}, window, batch_steps)
    axes[-1].set_title(f"({'abc'[len(modes)]}) " + axes[-1].get_title(), fontsize=10)
    axes[-1].get_legend().remove()  # one legend for every panel, below them, off the data
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    band_legend(axes[-1], fig, loc="lower center", ncol=len(runs) + 2, fontsize=8, frameon=False)
    return fig


def figure_embeddings(embeddings: Any, k: int, title: str, clim: tuple[float, float],
                      lims: tuple | None = None, columns: int = 5):
    """The paper's Figures 1-2: one panel per batch of one run's embedded states, coloured by
    Q(s, first action) on the shared scale `clim`; `lims` ((x0, x1), (y0, y1)) fixes the axes
    (reference mode: every panel in the same map)."""
    import matplotlib.pyplot as plt

    batches = sorted(embeddings["episode"].unique())
    cols = min(columns, len(batches))
    rows = int(np.ceil(len(batches) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.5 * rows), squeeze=False)
    for ax in axes.ravel()[len(batches):]:
        ax.axis("off")
    for ax, episode in zip(axes.ravel(), batches):
        part = embeddings[embeddings["episode"] == episode]
        plot_embedding(ax, part[["x", "y"]].to_numpy(), part["q_first_action"], vmin=clim[0],
                       vmax=clim[1])
        ax.set_title(f"episodes {max(1, episode - k + 1)}-{episode}", fontsize=8)
        if lims is not None:
            ax.set_xlim(*lims[0])
            ax.set_ylim(*lims[1])
    fig.colorbar(axes.ravel()[0].collections[0], ax=axes, shrink=0.8, label="Q(s, first action)")
    fig.suptitle(title)
    return fig


def figure_heldout(grids: dict, low: Any, high: Any, baseline: str = "baseline"):
    """Held-out mean greedy return per start over the (x, theta) box, per method (`grids`: method
    -> (n, n) image), then each method minus `baseline`."""
    import matplotlib.pyplot as plt

    others = [m for m in grids if m != baseline]
    fig, axes = plt.subplots(1, len(grids) + len(others), figsize=(4.4 * (len(grids) + len(others)), 4),
                             layout="constrained", squeeze=False)
    axes = axes[0]
    for ax, (method, grid) in zip(axes, grids.items()):
        plot_heatmap(ax, grid, low, high, vmin=0, vmax=500)
        ax.set_title(f"{method}: mean greedy return", fontsize=10)
    fig.colorbar(axes[0].images[0], ax=axes[:len(grids)], shrink=0.8, label="return")
    if others:
        lim = max(1.0, max(np.abs(grids[m] - grids[baseline]).max() for m in others))
        for ax, method in zip(axes[len(grids):], others):
            plot_heatmap(ax, grids[method] - grids[baseline], low, high, cmap="RdBu", vmin=-lim,
                         vmax=lim)
            ax.set_title(f"{method} - {baseline}", fontsize=10)
        fig.colorbar(axes[-1].images[0], ax=axes[len(grids):], shrink=0.8,
                     label="return difference")
    for ax in axes[1:]:
        ax.set_ylabel("")
    return fig


def figure_sensitivity(rows: list[dict]):
    """APC increase over the baseline against the cell size (rows of
    `replication.analysis.report.sensitivity_table`), one line with intervals per method."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2))
    plot_effects(ax, rows, "cell size", "APC increase %", lambda r: f"{r['method']} vs baseline")
    ax.set_xlabel("cell size (t-SNE units)")
    ax.set_ylabel("APC increase at the end [%]")
    ax.legend(fontsize=8)
    return fig


def figure_frames(frames: dict):
    """Rendered frames stacked vertically, one titled panel each (the paper's Figure 4)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(frames), 1, figsize=(9, 2.3 * len(frames)), squeeze=False)
    for ax, (title, frame) in zip(axes[:, 0], frames.items()):
        ax.imshow(frame)
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    return fig


SHARE_STYLES = ("-", "--", ":", "-.")
"""Line styles of the exploring-share panel, in the order the methods are drawn."""


def figure_starts(episodes_by_method: dict, names: tuple[str, ...], low: Any, high: Any,
                  window: int = 50):
    """Where each method's starts went, and how often its selector explored.

    Two components (CartPole's (x, theta)): one 2-D histogram of starts per method. More
    (highway's 9): one row of per-component histograms per method. Last panel: the share of
    exploring proposals (RRT) over episodes, a `window`-episode mean over seeds."""
    import matplotlib.pyplot as plt

    methods = list(episodes_by_method)
    columns = [f"start_{n}" for n in names]
    two_d = len(names) == 2
    shape = (1, len(methods) + 1) if two_d else (len(methods) + 1, len(names))
    fig, axes = plt.subplots(*shape, figsize=(4 * shape[1] if two_d else 2.2 * shape[1],
                                              3.6 if two_d else 1.8 * shape[0]), squeeze=False)
    for row, method in enumerate(methods):
        starts = episodes_by_method[method][columns].to_numpy(np.float64)
        if two_d:
            ax = axes[0, row]
            *_, image = ax.hist2d(starts[:, 0], starts[:, 1], bins=30,
                                  range=[[low[0], high[0]], [low[1], high[1]]], cmap="viridis")
            ax.set(title=f"{method}: starts", xlabel=axis_label(names[0]),
                   ylabel=axis_label(names[1]))
            fig.colorbar(image, ax=ax, label="starts per bin")
            continue
        for j, name in enumerate(names):
            ax = axes[row, j]
            ax.hist(starts[:, j][np.isfinite(starts[:, j])], bins=20, range=(low[j], high[j]))
            ax.set_title(method if j == 0 else "", fontsize=8, loc="left")
            ax.set_xlabel(axis_label(name), fontsize=6)
            ax.set_ylabel("starts" if j == 0 else "", fontsize=6)
            ax.tick_params(labelsize=6)
    share_ax = axes[0, -1] if two_d else axes[-1, 0]
    drawn = 0
    for method, episodes in episodes_by_method.items():
        explored = episodes.pivot(index="seed", columns="episode", values="explored").astype(float)
        if explored.notna().any().any():
            curve = explored.mean(axis=0).rolling(window, min_periods=1).mean()
            # methods that always explore (uniform, DESSCA) share the line at 1: each later
            # line is thinner and dashed differently, so every one stays visible
            share_ax.plot(curve.index, curve.to_numpy(), label=method,
                          linestyle=SHARE_STYLES[drawn % len(SHARE_STYLES)],
                          linewidth=max(3.0 - 0.8 * drawn, 1.0))
            drawn += 1
    share_ax.set(title="share of exploring starts", xlabel="episode", ylim=(0, 1.05))
    share_ax.legend(fontsize=7)
    if not two_d:
        for ax in axes[-1, 1:]:
            ax.axis("off")
    fig.tight_layout()
    return fig


def figure_fit_size(rows: list[dict]):
    """Per-batch APC increase over the control against the fit size (rows of
    `replication.analysis.report.fit_size_table`), with each row's bracket."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2))
    plot_effects(ax, rows, "fit states", "estimate",
                 lambda r: f"{r['method']} vs {r['control']} ({r['interval']})")
    ax.set_xlabel("states per per-batch t-SNE fit")
    ax.set_ylabel("per-batch APC increase [%]")
    ax.legend(fontsize=7)
    return fig


def plot_forest(ax: Any, rows: list[dict], labels: list[str]) -> Any:
    """A forest plot: per label (top to bottom) and method, the effect ``estimate`` with its
    ``[low, high]`` bracket (rows carry ``learner``, ``method``, ``control``, ``interval``);
    a dagger marks a range bracket (fewer than 10 runs), not a confidence interval. Rows without
    a number (``interval: "none"``) are not drawn."""
    rows = [r for r in rows if r.get("interval") != "none"]
    methods = list(dict.fromkeys(r["method"] for r in rows))
    offsets = np.linspace(-0.15, 0.15, len(methods)) if len(methods) > 1 else [0.0]
    for method, offset in zip(methods, offsets):
        part = {r["learner"]: r for r in rows if r["method"] == method}
        ys = [i + offset for i, lab in enumerate(labels) if lab in part]
        got = [part[lab] for lab in labels if lab in part]
        est = np.array([r["estimate"] for r in got])
        err = [est - [r["low"] for r in got], np.array([r["high"] for r in got]) - est]
        ax.errorbar(est, ys, xerr=err, fmt="o", capsize=3,
                    label=f"{method} vs {got[0]['control']}" if got else method)
    ax.axvline(0, color="grey", lw=0.6)
    ax.set_yticks(range(len(labels)))
    ax.set_yticklabels([lab + (" †" if any(r["learner"] == lab and r["interval"] == "range"
                                          for r in rows) else "") for lab in labels], fontsize=8)
    ax.set_ylim(len(labels) - 0.5, -0.5)  # first label on top (idempotent under sharey)
    return ax


def figure_forest(rows_by_metric: dict[str, list[dict]], labels: list[str]):
    """One forest panel per metric (title: the metric), learners top to bottom in `labels`."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(rows_by_metric), figsize=(4.2 * len(rows_by_metric),
                                                              0.45 * len(labels) + 1.6),
                             sharey=True, squeeze=False)
    for ax, (metric, rows) in zip(axes[0], rows_by_metric.items()):
        plot_forest(ax, rows, labels)
        ax.set(title=metric, xlabel="increase over baseline [%] (95 % paired bootstrap)")
    axes[0, 0].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


def figure_greedy_curves(curves: dict[str, dict[str, tuple]], ncols: int = 3,
                         ylim: tuple[float, float] | None = (0, 520),
                         xlabel: str = "training episode"):
    """One panel per learner (or task): mean greedy return (common protocol) over training
    episodes (or env steps: `xlabel`) per method, with 95 % bootstrap bands;
    ``curves[panel][method] = (x (T,), (runs, T))``; `ylim` None: each panel's own range."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    n = len(curves)
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 2.9 * nrows), squeeze=False)
    methods = list(dict.fromkeys(m for by_method in curves.values() for m in by_method))
    for ax, (learner, by_method) in zip(axes.flat, curves.items()):
        for method, (x, values) in by_method.items():
            plot_band(ax, x, values, method, color=f"C{methods.index(method)}")
        ax.set(title=f"{learner} ({_runs_per_method(by_method)})", xlabel=xlabel,
               ylabel="greedy return")
        if ylim is not None:
            ax.set_ylim(*ylim)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    # one legend for every panel, below them, off the data; each panel's title gives its n
    fig.tight_layout(rect=(0, 0.5 / fig.get_figheight(), 1, 1))
    lines = [Line2D([], [], color=f"C{i}", label=method) for i, method in enumerate(methods)]
    band_legend(lines, fig, loc="lower center", ncol=len(methods) + 2, fontsize=8, frameon=False)
    return fig


def _runs_per_method(by_method: dict[str, tuple]) -> str:
    """``n=20`` when every method of a panel has that many runs, else each method's n."""
    counts = {method: len(values) for method, (_, values) in by_method.items()}
    if len(set(counts.values())) == 1:
        return f"n={next(iter(counts.values()))} per method"
    return ", ".join(f"{method} n={n}" for method, n in counts.items())


def figure_apc_by_mode(curves: dict[tuple[str, str], Any], episodes: Any,
                       modes: tuple[str, ...] = ("per-batch", "reference")):
    """APC after each batch against `episodes`, a panel per embedding mode of `modes`, a line per
    start distribution: ``curves[(name, mode)]`` holds its values."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(modes), figsize=(4.5 * len(modes), 3.2), sharey=True,
                             squeeze=False)
    names = list(dict.fromkeys(name for name, _ in curves))
    for ax, mode in zip(axes[0], modes):
        for name in names:
            ax.plot(episodes, curves[(name, mode)], marker="o", label=name)
        ax.set_title(f"{mode} mode")
        ax.set_xlabel("episode")
    axes[0, 0].set_ylabel("APC")
    axes[0, -1].legend()
    fig.tight_layout()
    return fig


def figure_occupancy_maps(maps: dict[str, tuple[OccupancyGrid, Any, Any]],
                          clim: tuple[float, float] = (-0.21, 0.21),
                          value: str = "pole angle θ [rad]"):
    """A panel per start distribution: its occupancy grid (occupied cells grey) with the
    embedded states of its last batch coloured by a state value, `value` naming it on the
    shared colorbar (``maps[name] = (grid, embedding, values)``)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(maps), figsize=(4.5 * len(maps) + 1, 4), sharex=True,
                             sharey=True, squeeze=False)
    for ax, (name, (grid, embedding, values)) in zip(axes[0], maps.items()):
        plot_occupancy(ax, grid)
        plot_embedding(ax, embedding, values, vmin=clim[0], vmax=clim[1], cmap="coolwarm")
        ax.set_xlabel(f"{name} (t-SNE map, no units)")
    occupancy_legend(axes[0][0], loc="lower left")
    fig.colorbar(axes[0][-1].collections[-1], ax=list(axes[0]), label=value, shrink=0.9)
    return fig



def plot_verdict(ax: Any, rows: list[Effect], family: str) -> Any:
    """One family's primary rows (`replication.analysis.effects.Effect`): each comparison's
    percent increase with its 95 % interval, and the paper's number where it applies."""
    rows = [r for r in rows if r.family == family]
    y = np.arange(len(rows))[::-1]
    for yi, r in zip(y, rows):
        color = {("coverage", "baseline"): "C0", ("uniform", "baseline"): "C1"}.get(
            (r.method, r.control), "C2")
        ax.errorbar(r.estimate, yi, xerr=[[r.estimate - r.low], [r.high - r.estimate]],
                    fmt="o", color=color, capsize=3)
        if r.paper is not None:
            ax.plot(r.paper, yi, marker="*", color="C3", markersize=11, linestyle="none",
                    label="paper" if yi == max(y[[q.paper is not None for q in rows]]) else None)
        if not r.higher_is_better:  # a time to a threshold: below 0 is better
            ax.annotate("fewer is better", xy=(r.low, yi), xytext=(-6, 5),
                        textcoords="offset points", ha="right", fontsize=6, color=color,
                        arrowprops={"arrowstyle": "<-", "color": color, "lw": 0.8})
    ax.axvline(0, color="k", linewidth=0.8)
    ax.set_yticks(y, [f"{r.name}{'' if r.higher_is_better else ' (fewer is better)'}"
                      f"\n{r.method} vs {r.control}" for r in rows], fontsize=7)
    ax.set_xlabel("increase over the control [%], 95 % CI")
    return ax


def figure_verdict(rows: list[Effect], panels: tuple):
    """Each family's primary rows side by side (`plot_verdict`), one panel per (family, title):
    a study's ``tuple(study.families.items())``."""
    import matplotlib.pyplot as plt

    height = max(4.2, 0.45 * max(sum(r.family == f for r in rows) for f, _ in panels))
    fig, axes = plt.subplots(1, len(panels), figsize=(11, height))
    for ax, (family, title) in zip(np.atleast_1d(axes), panels):
        plot_verdict(ax, rows, family)
        ax.set_title(title, fontsize=10)
        if any(r.paper is not None for r in rows if r.family == family):
            ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return fig


def plot_profiles(ax: Any, scores: dict, thresholds: Any, xlabel: str) -> Any:
    """Performance profiles (rliable's run-score distributions): per method, the fraction of
    runs whose score exceeds each threshold (`stats.performance_profile`)."""
    from replication.analysis.stats import performance_profile

    for method, values in scores.items():
        ax.plot(thresholds, performance_profile(values, thresholds), label=method)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("fraction of runs with score > x")
    ax.legend(fontsize=8)
    return ax


def figure_profiles(per_seed: dict, keys: dict[str, str], top: float = 500.0):
    """One performance-profile panel per endpoint of `keys` (column -> axis label)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(keys), figsize=(4 * len(keys), 3.4), sharey=True)
    thresholds = np.linspace(0, top, 201)
    for ax, (key, label) in zip(np.atleast_1d(axes), keys.items()):
        plot_profiles(ax, {m: f[key].to_numpy() for m, f in per_seed.items()}, thresholds, label)
    fig.tight_layout()
    return fig


def plot_reached(ax: Any, times: Any, reached: Any, budget: float, label: str,
                 color: str | None = None) -> Any:
    """The fraction of runs whose first greedy evaluation at or above the solved level came by
    each time (a Kaplan-Meier curve whose only censoring is at the `budget`: the runs that never
    reached it), as a step line ending at the budget."""
    times = np.asarray(times, dtype=np.float64)
    reached = np.asarray(reached, dtype=bool)
    events = np.sort(times[reached])
    x = np.concatenate([[0.0], events, [budget]])
    y = np.concatenate([[0.0], np.arange(1, len(events) + 1), [len(events)]]) / len(times)
    (line,) = ax.step(x, y, where="post", label=f"{label} ({len(events)} of {len(times)})",
                      color=color)
    ax.set_ylim(0, 1)
    return line


def figure_reached(per_seed: dict, solved: float, budget_episodes: int):
    """Per method, the fraction of runs that reached `solved` by each training episode and by
    each env step (`plot_reached`); the legend counts the runs that ever did."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    budget_steps = max(float(f["steps_to_solve"].max()) for f in per_seed.values())
    for method, frame in per_seed.items():
        plot_reached(axes[0], frame["episodes_to_solve"], frame["solved"], budget_episodes, method)
        plot_reached(axes[1], frame["steps_to_solve"], frame["solved"], budget_steps, method)
    axes[0].set_xlabel("training episode")
    axes[1].set_xlabel("training env steps")
    axes[0].set_ylabel(f"fraction of runs whose greedy\nevaluation has reached {solved:g}")
    for ax in axes:
        ax.legend(fontsize=8, loc="upper left", title="runs that reached it", title_fontsize=8)
    fig.suptitle(f"First greedy evaluation at or above {solved:g}: sooner is better", fontsize=10)
    fig.tight_layout()
    return fig


def figure_t_curve(curve: Any, pairs: tuple[str, ...] = ("x", "theta")):
    """The T curve (`replication.studies.measures.t_curve` rows with a ``method`` column): mean
    occupied lattice cells per method against T, then per start component the median over runs
    of the correlation of the state at T with its episode's start."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 1 + len(pairs), figsize=(4.6 * (1 + len(pairs)), 3.6),
                             layout="constrained")
    steps = np.sort(curve["T"].unique())
    for method, g in curve.groupby("method", sort=False):
        wide = g.pivot(index="seed", columns="T", values="cells")[steps]
        plot_band(axes[0], steps, wide.to_numpy(np.float64), method)
        for ax, name in zip(axes[1:], pairs):
            median = g.groupby("T")[f"r_{name}"].median().reindex(steps)
            ax.plot(steps, median, marker="o", label=method)
    axes[0].set(xlabel="T: states at this episode step or later", ylabel="occupied lattice cells")
    band_legend(axes[0], axes[0], fontsize=7)
    for ax, name in zip(axes[1:], pairs):
        ax.axhline(0, color="grey", lw=0.5)
        ax.set(xlabel="T (episode step)", ylabel=f"median r({name} at T, start {name})",
               ylim=(-0.2, 1.05))
        ax.legend(fontsize=8)
    return fig


def figure_free_parameters(rows: list[dict], paper: float, key: str = "apc vs baseline"):
    """The increase `key` of each free-parameter setting (rows of
    `replication.studies.policy_coverage.rrt_rows`: one point with its interval per RRT step,
    a line per epsilon decay), against the RRT step on a log axis, with the paper's number."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 3.4), layout="constrained")
    for decay in dict.fromkeys(r["epsilon_decay"] for r in rows):
        part = sorted((r for r in rows if r["epsilon_decay"] == decay), key=lambda r: r["rrt_step"])
        x = np.array([r["rrt_step"] for r in part])
        y = np.array([r[key]["estimate"] for r in part])
        err = [y - [r[key]["low"] for r in part], np.array([r[key]["high"] for r in part]) - y]
        ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=f"epsilon decay {decay:g}")
    ax.axhline(0, color="grey", lw=0.5)
    ax.axhline(paper, color="black", ls=":", lw=1, label=f"the paper: +{paper:g} %")
    ax.set_xscale("log")
    ax.set(xlabel="RRT step (box-normalized)", ylabel=f"{key}: increase [%]")
    ax.legend(fontsize=8)
    return fig
