"""Plot functions: each takes a matplotlib ``ax``, draws on it, and returns it."""

from __future__ import annotations

from typing import Any

import numpy as np

from replication.coverage import OccupancyGrid

__all__ = ["plot_occupancy", "plot_embedding"]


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
    (shaded) and +-1 standard deviation (dashed); the legend label states n."""
    from replication.stats import mean_band

    values = np.asarray(values, dtype=np.float64)
    band = mean_band(values)
    line, = ax.plot(x, band["mean"], color=color, label=f"{label} (n={len(values)})")
    ax.fill_between(x, band["low"], band["high"], color=line.get_color(), alpha=0.3, lw=0)
    for sign in (-1, 1):
        ax.plot(x, band["mean"] + sign * band["sd"], color=line.get_color(), ls="--", lw=0.7)
    return ax


def plot_heatmap(ax: Any, values: Any, low: Any, high: Any, *, cmap: str = "viridis",
                 vmin: float | None = None, vmax: float | None = None,
                 labels: tuple[str, str] = ("cart position x", "pole angle θ [rad]")) -> Any:
    """`values` (nx, ny) over the box [low, high] of (x, theta) as an image."""
    values = np.asarray(values, dtype=np.float64)
    ax.imshow(values.T, origin="lower", aspect="auto", cmap=cmap, vmin=vmin, vmax=vmax,
              extent=(low[0], high[0], low[1], high[1]), interpolation="nearest")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    return ax
