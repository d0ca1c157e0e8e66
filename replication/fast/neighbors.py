"""The exact shortcut of openTSNE's neighbour query in reference placement (scikit-learn 1.9.1's
index): the set of each point's k nearest reference states, found by a k-d tree where that set
is unambiguous.

openTSNE's exact index finds three times the perplexity of neighbours (90) where the median
placement reads 25. The median reads the set, not its order, and a set of k nearest is unique
unless the k-th and (k+1)-th distances tie; scikit-learn's k-d or ball tree and scipy's k-d tree
compute each distance directly (no expanded dot products), within a few units of rounding, so a
gap above the tolerance makes both sets the true one. Rows with a smaller gap, and indexes that
are not a tree (scikit-learn's brute force for more than 15 features, whose distances expand),
are answered by openTSNE's query itself. Which index openTSNE built is read from
scikit-learn's private ``_fit_method``: hence the version gate (`replication.fast.proven`).
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from replication.fast.proven import enabled

__all__ = ["nearest_set"]


def nearest_set(affinities: Any, tree: Callable[[], Any], x: np.ndarray, k: int,
                tolerance: float) -> np.ndarray:
    """Indices (n, k) of each row of `x`'s `k` nearest reference states: the set openTSNE's
    `affinities` index gives as the first `k` of its query for three times the perplexity.
    `tree()`: a scipy k-d tree of the same standardized reference states (built on demand)."""
    query_k = min(affinities.n_samples, int(3 * affinities.perplexity))
    index = getattr(affinities.knn_index, "index", None)
    if (k >= query_k or not enabled("knn_tree")
            or getattr(index, "_fit_method", None) not in ("kd_tree", "ball_tree")):
        return affinities.knn_index.query(x, query_k)[0][:, :k]
    distance, nearest = tree().query(x, k=k + 1)
    neighbors = nearest[:, :k]
    ambiguous = distance[:, k] - distance[:, k - 1] <= tolerance * distance[:, k]
    if ambiguous.any():
        neighbors[ambiguous] = affinities.knn_index.query(x[ambiguous], query_k)[0][:, :k]
    return neighbors
