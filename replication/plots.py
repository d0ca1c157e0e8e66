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
