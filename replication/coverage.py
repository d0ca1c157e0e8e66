"""Approximate Pseudo-Coverage (APC), the paper's Algorithm 1.

States visited during training are embedded in 2-D by t-SNE (openTSNE), the embedded points
vote into an occupancy grid of square cells, and APC is the share of the grid's cells that hold
at least one vote. The grid grows with the embedding's extent (the paper's *AdjustGrid*) while
earlier votes stay on the same lattice, and votes accumulate across batches of ``k`` episodes.

Pure numerics: this module imports no environment.

Two embedding modes (`CoverageTracker`):

``"per-batch"``
    The paper as written: every batch gets a fresh t-SNE fit and its occupied cells are added to
    the running grid. Maps from separate fits are **not aligned** (t-SNE is invariant to rotation
    and reflection, and each fit places clusters anew), so a cell of batch 3 and the same cell of
    batch 4 need not hold similar states; the extent of a fit also grows with its number of
    points. APC in this mode is the paper's number, not a quantity comparable across runs.
``"reference"``
    Our improvement: one t-SNE map is fitted once (on a reference sample of states, or on the
    first batch) and every batch is *placed* into it (`ReferenceMap.place`: each new point starts
    at the median of its nearest reference neighbours, optionally refined by openTSNE's
    ``transform``). The lattice is fixed by that map, so the same state always lands in the same
    cell and APC is comparable across batches, runs and methods that share the map.

States are standardized before embedding (``standardize=True``, the default): each component is
centred and divided by its standard deviation, so that CartPole's angle (about +-0.2 rad) is not
drowned by its velocities (several units). In ``"reference"`` mode the mean and scale come from
the reference sample and are applied unchanged to every later batch (otherwise one state would
move between batches); in ``"per-batch"`` mode each batch uses its own. A constant component has
scale 1 (it is only centred).
"""

from __future__ import annotations

import numbers
import warnings
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from replication.fast.neighbors import nearest_set
from replication.fast.tsne_descent import tsne_class
from replication.seeding import int_seed, rng
from replication.validation import check_int, check_positive

__all__ = [
    "MODES",
    "lattice_cells",
    "MIN_FIT_POINTS",
    "DEFAULT_MAX_EMBEDDED",
    "DEFAULT_TSNE",
    "approximate_pseudo_coverage",
    "OccupancyGrid",
    "ReferenceMap",
    "BatchCoverage",
    "CoverageTracker",
    "CoverageWarning",
]

MODES = ("per-batch", "reference")

MIN_FIT_POINTS = 10
"""Fewest points a t-SNE fit accepts. Batches of at least this many points are fitted with
perplexity ``min(perplexity, (n - 1) / 3)`` (openTSNE needs ``3 * perplexity`` neighbours)."""

DEFAULT_MAX_EMBEDDED = {"reference": 5000, "per-batch": 2000}
"""Points embedded per batch when ``max_embedded`` is None: placement into a reference map is
cheap enough for 5k points, a per-batch fit costs many times more per point, so it takes 2k
(the costs per size: ``benchmarks/apc_result.md`` and ``benchmarks/tsne_descent_result.md``)."""

DEFAULT_TSNE: Mapping[str, Any] = {
    "neighbors": "exact",
    "early_exaggeration_iter": 125,
    "n_iter": 250,
    "n_jobs": 1,
}
"""Our openTSNE settings for every fit (overridable with ``tsne_kwargs``). Exact neighbours: the
states are low-dimensional (4-D CartPole, 25-D highway), where exact search beats Annoy both to
fit and, above all, to place new points. Half of openTSNE's default iterations. The costs and the
APC change of both choices: ``benchmarks/apc_result.md``."""


# ----------------------------------------------------------------------------- validation


def _check_cell_size(cell_size: float) -> float:
    return check_positive(cell_size, "cell_size")


def _check_states(states: Any, what: str, n_features: int | None = None) -> np.ndarray:
    """`states` as a float64 (n, d) array, or a ValueError naming what is wrong."""
    try:
        array = np.asarray(states, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{what} must be a numeric array: {err}") from None
    if array.ndim != 2:
        raise ValueError(f"{what} must have shape (n, d), got shape {array.shape}")
    if array.shape[0] == 0:
        raise ValueError(f"{what} is empty (shape {array.shape}): nothing to embed")
    if array.shape[1] == 0:
        raise ValueError(f"{what} has no components (shape {array.shape})")
    if n_features is not None and array.shape[1] != n_features:
        raise ValueError(
            f"{what} must have {n_features} components per row, got shape {array.shape}"
        )
    bad = ~np.isfinite(array)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise ValueError(
            f"{what} holds {int(bad.sum())} non-finite values (first at row {row}, "
            f"column {col}: {array[row, col]})"
        )
    return array


# ----------------------------------------------------------------------------- the grid


class OccupancyGrid:
    """A growing grid of square cells of side `cell_size` that counts votes of 2-D points.

    The lattice is anchored at the lower-left corner of the first points seen; later points
    extend the grid (AdjustGrid) to the union of all extents while every earlier vote keeps its
    cell. ``total`` counts every cell of the bounding rectangle, occupied or not.

    Example:

        >>> from replication.coverage import OccupancyGrid
        >>> grid = OccupancyGrid(cell_size=1.0).vote([[0.5, 0.5], [3.5, 1.5]])
        >>> grid.occupied, grid.total, grid.apc
        (2, 8, 0.25)
    """

    def __init__(self, cell_size: float) -> None:
        self.cell_size = _check_cell_size(cell_size)
        self._origin: np.ndarray | None = None
        self._lo = np.zeros(2, dtype=np.int64)
        self._hi = np.full(2, -1, dtype=np.int64)
        self._keys = np.empty((0, 2), dtype=np.int64)
        self._counts = np.empty(0, dtype=np.int64)

    def _cells(self, points: Any) -> np.ndarray:
        points = _check_states(points, "points", n_features=2)
        if self._origin is None:
            self._origin = points.min(axis=0)
        cells = np.floor((points - self._origin) / self.cell_size).astype(np.int64)
        if self.total == 0:
            self._lo, self._hi = cells.min(axis=0), cells.max(axis=0)
        else:
            self._lo = np.minimum(self._lo, cells.min(axis=0))
            self._hi = np.maximum(self._hi, cells.max(axis=0))
        return cells

    def expand(self, points: Any) -> "OccupancyGrid":
        """Grow the grid to cover `points` (n, 2) without voting them."""
        self._cells(points)
        return self

    def vote(self, points: Any) -> "OccupancyGrid":
        """Grow the grid to cover `points` (n, 2) and add one vote per point to its cell."""
        cells = self._cells(points)
        keys, inverse = np.unique(
            np.concatenate([self._keys, cells]), axis=0, return_inverse=True
        )
        weights = np.concatenate([self._counts, np.ones(len(cells), dtype=np.int64)])
        self._counts = np.bincount(inverse.ravel(), weights=weights, minlength=len(keys)).astype(
            np.int64
        )
        self._keys = keys
        return self

    @property
    def occupied(self) -> int:
        """Number of cells holding at least one vote."""
        return int(len(self._keys))

    @property
    def total(self) -> int:
        """Number of cells in the grid's bounding rectangle."""
        return int(np.prod(np.maximum(self._hi - self._lo + 1, 0)))

    @property
    def apc(self) -> float:
        """Approximate Pseudo-Coverage: occupied / total cells, a fraction in [0, 1]."""
        if self.total == 0:
            raise RuntimeError("the grid is empty: vote or expand points before reading APC")
        return self.occupied / self.total

    @property
    def shape(self) -> tuple[int, int]:
        """Cells along (x, y)."""
        return tuple(int(v) for v in np.maximum(self._hi - self._lo + 1, 0))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """The grid's outer boundary ``(xmin, xmax, ymin, ymax)`` in point coordinates
        (matplotlib's ``imshow(extent=...)`` order)."""
        if self._origin is None:
            raise RuntimeError("the grid is empty: vote or expand points first")
        low = self._origin + self._lo * self.cell_size
        high = self._origin + (self._hi + 1) * self.cell_size
        return float(low[0]), float(high[0]), float(low[1]), float(high[1])

    def counts(self) -> np.ndarray:
        """Votes per cell as a dense (ny, nx) array, row 0 at the bottom (``origin="lower"``)."""
        nx, ny = self.shape
        dense = np.zeros((ny, nx), dtype=np.int64)
        if self.occupied:
            rel = self._keys - self._lo
            dense[rel[:, 1], rel[:, 0]] = self._counts
        return dense


def approximate_pseudo_coverage(points: Any, cell_size: float) -> float:
    """APC of 2-D points (n, 2): occupied / total cells of a regular grid of square cells of side
    `cell_size` spanning the points' extent. In (0, 1].

    Example:

        >>> from replication.coverage import approximate_pseudo_coverage
        >>> approximate_pseudo_coverage([[0.5, 0.5], [1.5, 0.5], [3.5, 1.5]], cell_size=1.0)
        0.375
    """
    return OccupancyGrid(cell_size).vote(points).apc


def lattice_cells(states: Any, center: Any, scale: Any, cell: float) -> int:
    """How many cells of a fixed lattice `states` (n, d) occupy: each coordinate standardized as
    ``(s - center) / scale`` and binned into cells of side `cell` (standard units). A coverage
    count with no embedding and no reference region; it grows with every new cell visited.

    Example:

        >>> import numpy as np
        >>> from replication.coverage import lattice_cells
        >>> states = np.array([[0.0, 0.0], [0.1, 0.1], [1.2, 0.0]])
        >>> lattice_cells(states, center=[0, 0], scale=[1, 1], cell=1.0)
        2
    """
    states = _check_states(states, "states")
    center, scale = (np.asarray(v, dtype=np.float64) for v in (center, scale))
    if center.shape != (states.shape[1],) or scale.shape != center.shape or np.any(scale <= 0):
        raise ValueError(f"center and scale must be ({states.shape[1]},) with scale > 0, got "
                         f"{center.shape} and {scale.shape}")
    cells = np.floor((states - center) / scale / _check_cell_size(cell)).astype(np.int64)
    return int(len(np.unique(cells, axis=0)))


# ----------------------------------------------------------------------------- t-SNE maps


def _standardizer(states: np.ndarray, standardize: bool) -> tuple[np.ndarray, np.ndarray]:
    if not standardize:
        return np.zeros(states.shape[1]), np.ones(states.shape[1])
    scale = states.std(axis=0)
    return states.mean(axis=0), np.where(scale > 0, scale, 1.0)


def _effective_perplexity(n: int, perplexity: float) -> float:
    if n < MIN_FIT_POINTS:
        raise ValueError(
            f"a t-SNE fit needs at least {MIN_FIT_POINTS} points, got a batch of {n}: "
            "collect more states per batch (or place small batches into a reference map)"
        )
    return min(float(perplexity), (n - 1) / 3)


def _affinities(x: np.ndarray, perplexity: float, n_jobs: int):
    from openTSNE.affinity import PerplexityBasedNN

    return PerplexityBasedNN(
        x, perplexity=perplexity, method="exact", n_jobs=n_jobs, random_state=0, verbose=False
    )


def _fit_tsne(x: np.ndarray, perplexity: float, seed: int, tsne_kwargs: Mapping | None):
    """A 2-D openTSNE fit of standardized `x` (n, d); returns (embedding (n, 2), affinities).

    openTSNE's ``TSNE.fit`` with its Barnes-Hut loop compiled (`replication.fast.tsne_descent`: the
    same embedding bit for bit), or openTSNE's own where that rewrite is off
    (`replication.fast.proven`)."""
    TSNE = tsne_class()
    settings = {**DEFAULT_TSNE, **(tsne_kwargs or {})}
    settings.pop("perplexity", None)
    settings.pop("random_state", None)
    n_jobs = int(settings.get("n_jobs", 1))
    perplexity = _effective_perplexity(len(x), perplexity)
    affinities = None
    if settings.get("neighbors") == "exact":
        affinities = _affinities(x, perplexity, n_jobs)
    tsne = TSNE(perplexity=perplexity, random_state=seed, **settings)
    embedding = tsne.fit(x, affinities=affinities)
    return np.asarray(embedding, dtype=np.float64), embedding.affinities


class ReferenceMap:
    """A fitted 2-D t-SNE map of reference states, into which new states are placed.

    Build with `ReferenceMap.fit`, or rebuild a saved map with `ReferenceMap.from_arrays` (the map
    is plain arrays: reference states, their 2-D positions and the standardization, so it can be
    stored as parquet/npz and never needs unpickling). A rebuilt map places points exactly as the
    fitted one did.

    Example:

        >>> import numpy as np
        >>> from replication.coverage import ReferenceMap
        >>> states = np.random.default_rng(0).normal(size=(300, 4))
        >>> reference = ReferenceMap.fit(states, seed=0)
        >>> reference.place(states[:5]).shape
        (5, 2)
    """

    def __init__(
        self,
        states: np.ndarray,
        embedding: np.ndarray,
        mean: np.ndarray,
        scale: np.ndarray,
        perplexity: float,
        _affinities_obj: Any = None,
    ) -> None:
        from openTSNE import TSNEEmbedding

        self.states = states
        self.embedding = embedding
        self.mean = mean
        self.scale = scale
        self.perplexity = perplexity
        x = (states - mean) / scale
        if _affinities_obj is None:
            _affinities_obj = _affinities(x, perplexity, 1)
        self._tsne = TSNEEmbedding(embedding, _affinities_obj, random_state=0)

    @property
    def n_features(self) -> int:
        return int(self.states.shape[1])

    @classmethod
    def fit(
        cls,
        states: Any,
        *,
        seed: int = 0,
        perplexity: float = 30.0,
        standardize: bool = True,
        tsne_kwargs: Mapping | None = None,
    ) -> "ReferenceMap":
        """Fit a map on reference `states` (n, d), n >= MIN_FIT_POINTS."""
        states = _check_states(states, "reference states")
        mean, scale = _standardizer(states, standardize)
        perplexity = _effective_perplexity(len(states), perplexity)
        embedding, affinities = _fit_tsne(
            (states - mean) / scale, perplexity, int_seed(seed, "coverage/tsne", 0), tsne_kwargs
        )
        if (tsne_kwargs or {}).get("neighbors", DEFAULT_TSNE["neighbors"]) != "exact":
            affinities = None  # rebuilt with exact neighbours, which place points fast
        return cls(states, embedding, mean, scale, perplexity, affinities)

    @classmethod
    def from_arrays(
        cls,
        states: Any,
        embedding: Any,
        *,
        mean: Any,
        scale: Any,
        perplexity: float,
    ) -> "ReferenceMap":
        """Rebuild a map from `to_arrays()` output."""
        states = _check_states(states, "reference states")
        embedding = _check_states(embedding, "reference embedding", n_features=2)
        if len(embedding) != len(states):
            raise ValueError(
                f"reference embedding has {len(embedding)} rows but there are {len(states)} states"
            )
        mean = np.asarray(mean, dtype=np.float64)
        scale = np.asarray(scale, dtype=np.float64)
        if mean.shape != (states.shape[1],) or scale.shape != (states.shape[1],):
            raise ValueError(
                f"mean and scale must have shape ({states.shape[1]},), got {mean.shape} and "
                f"{scale.shape}"
            )
        if not (np.all(np.isfinite(scale)) and np.all(scale > 0)):
            raise ValueError(f"scale must be positive and finite, got {scale}")
        return cls(states, embedding, mean, scale, float(perplexity))

    def to_arrays(self) -> dict[str, Any]:
        """The map as plain arrays and numbers (inverse of `from_arrays`)."""
        return {
            "states": self.states,
            "embedding": self.embedding,
            "mean": self.mean,
            "scale": self.scale,
            "perplexity": self.perplexity,
        }

    OUTSIDE_QUANTILE = 0.99
    """A placed state counts as outside the reference cloud when its distance to the nearest
    reference state exceeds this quantile of the reference states' own nearest-neighbour
    distances (standardized units)."""

    def outside_share(self, states: Any) -> float:
        """The share of `states` (n, d) lying outside the reference cloud (`OUTSIDE_QUANTILE`).

        Median placement puts every new state at the median position of its nearest reference
        states, so a state far from all of them still lands inside the map: it is not clamped
        visibly, it is placed beside its nearest (distant) neighbours. This share says how often
        that happened."""
        states = _check_states(states, "states", n_features=self.n_features)
        tree = self._reference_tree()
        if getattr(self, "_outside_radius", None) is None:
            own, _ = tree.query(tree.data, k=2)
            self._outside_radius = float(np.quantile(own[:, 1], self.OUTSIDE_QUANTILE))
        distance, _ = tree.query((states - self.mean) / self.scale, k=1)
        return float(np.mean(distance > self._outside_radius))

    def _reference_tree(self):
        """A scipy k-d tree of the standardized reference states (built once)."""
        from scipy.spatial import cKDTree

        if getattr(self, "_tree", None) is None:
            self._tree = cKDTree((self.states - self.mean) / self.scale)
        return self._tree

    TIE_TOLERANCE = 1e-9
    """Relative gap between a point's k-th and (k+1)-th nearest reference distances below which
    `_nearest` asks openTSNE's own index which of them is in (about 10^7 times the rounding error
    of either distance)."""

    def _nearest(self, x: np.ndarray, k: int) -> np.ndarray:
        """Indices (n, k) of each row's `k` nearest reference states: the set openTSNE's exact
        index gives as the first `k` of its query for three times the perplexity (``to_new``'s).

        The set, not the query: `replication.fast.neighbors.nearest_set` finds it with a k-d
        tree where the gap between the k-th and (k+1)-th distances exceeds `TIE_TOLERANCE`, and
        asks openTSNE's index otherwise. Tested bitwise against ``prepare_partial``, ties
        included."""
        return nearest_set(self._tsne.affinities, self._reference_tree, x, k, self.TIE_TOLERANCE)

    def _median_placement(self, x: np.ndarray, k: int) -> np.ndarray:
        """openTSNE's ``prepare_partial(x, initialization="median", k=k)`` without the affinities
        of the new points to the map, which the median never reads (most of a placement's
        cost): the same neighbours (`_nearest`) and the same median, so the same positions
        (tested bitwise against ``prepare_partial``)."""
        from openTSNE import initialization

        return initialization.median(self._tsne, self._nearest(x, k))

    def place(self, states: Any, n_iter: int = 0) -> np.ndarray:
        """2-D positions (n, 2) of new `states` (n, d) in this map.

        Each point starts at the median position of its 25 nearest reference states (openTSNE
        ``prepare_partial``'s median initialization, `_median_placement`); with ``n_iter > 0``
        openTSNE's ``transform`` then optimizes it for that many iterations against the fixed
        reference points.
        """
        states = _check_states(states, "states", n_features=self.n_features)
        check_int(n_iter, "n_iter", minimum=0)
        x = (states - self.mean) / self.scale
        k = min(25, len(self.states))
        if n_iter == 0:
            placed = self._median_placement(x, k)
        else:
            placed = self._tsne.transform(x, initialization="median", k=k, n_iter=int(n_iter))
        return np.array(placed, dtype=np.float64)


# ----------------------------------------------------------------------------- the tracker


@dataclass(frozen=True)
class BatchCoverage:
    """Coverage after one batch.

    ``embedding`` (m, 2) holds the 2-D positions of the batch's embedded states and ``indices``
    (m,) their rows in the batch (the states carried from the previous batch first, then the
    batch as passed; a sorted subsample when there are more than ``max_embedded``). ``carried``:
    states held back for the next batch because they were too few to fit (then nothing was
    embedded, see `CoverageTracker.add_batch`).

    Example:

        >>> import numpy as np
        >>> from replication.coverage import CoverageTracker
        >>> tracker = CoverageTracker(cell_size=2.0, mode="per-batch", seed=0)
        >>> apc = tracker.add_batch(np.random.default_rng(0).normal(size=(200, 4)))
        >>> record = tracker.history[-1]  # a BatchCoverage
        >>> record.batch, record.n_states, record.occupied <= record.total
        (0, 200, True)
    """

    batch: int
    apc: float
    occupied: int
    total: int
    n_states: int
    indices: np.ndarray = field(repr=False)
    embedding: np.ndarray = field(repr=False)
    carried: int = 0


class CoverageWarning(UserWarning):
    """An APC whose meaning is narrower than it may look (a map of one run's own states).

    Example:

        >>> import warnings
        >>> import numpy as np
        >>> from replication.coverage import CoverageTracker, CoverageWarning
        >>> with warnings.catch_warnings(record=True) as said:
        ...     warnings.simplefilter("always")
        ...     _ = CoverageTracker(cell_size=2.0, seed=0).add_batch(np.random.default_rng(0).normal(size=(200, 4)))
        >>> [w.category is CoverageWarning for w in said]
        [True]
    """


SELF_FITTED = ("this CoverageTracker fitted its reference map on its own first batch, so its APC "
               "compares this run's batches with each other but not with another run's: to "
               "compare runs, give each tracker the same reference=ReferenceMap.fit(states), or "
               "use mode='per-batch'")
"""What `CoverageTracker` warns when it fits its own map."""


class CoverageTracker:
    """Algorithm 1 over batches of high-dimensional states (see the module docstring).

    Parameters
    ----------
    cell_size:
        Side of a grid cell, in t-SNE units, the map's own coordinates (no physical unit: a fit
        of a few thousand points spans roughly -50..50 to -100..100, so 2.0 gives a grid of
        about 50 to 100 cells a side).
    mode:
        ``"reference"`` (default, comparable across batches and runs) or ``"per-batch"``
        (the paper as written).
    max_embedded:
        Cap on the states embedded per batch, by a seeded subsample without replacement.
        None takes `DEFAULT_MAX_EMBEDDED` of the mode.
    seed:
        Seeds the subsamples and every t-SNE fit (openTSNE's ``random_state``), through
        named streams of `replication.seeding`: the same batches and seed give the same APC.
    reference:
        ``"reference"`` mode only: a `ReferenceMap`, or reference states (n, d) to fit one on.
        None fits the map on the first batch, whose points then also vote: then APC compares
        the batches of this run only (it warns, `CoverageWarning`); trackers that share one
        map give APC comparable across runs.
    standardize:
        Centre and scale the states before embedding (see the module docstring).
    perplexity:
        t-SNE perplexity of every fit (lowered for small batches, see `MIN_FIT_POINTS`).
    placement_iters:
        ``"reference"`` mode: optimization iterations after the median placement (0: none).
    tsne_kwargs:
        Overrides of `DEFAULT_TSNE` passed to ``openTSNE.TSNE`` (through
        `replication.fast.tsne_descent.TSNE`, which gives the same maps).

    Example:

        >>> import numpy as np
        >>> from replication.coverage import CoverageTracker, ReferenceMap
        >>> rng = np.random.default_rng(0)
        >>> shared = ReferenceMap.fit(rng.normal(size=(300, 4)), seed=0)  # one map: runs compare
        >>> tracker = CoverageTracker(cell_size=2.0, reference=shared, seed=0)
        >>> 0 < tracker.add_batch(rng.normal(size=(200, 4))) <= 1
        True
    """

    def __init__(
        self,
        cell_size: float,
        mode: str = "reference",
        max_embedded: int | None = None,
        seed: int = 0,
        reference: Any = None,
        *,
        standardize: bool = True,
        perplexity: float = 30.0,
        placement_iters: int = 0,
        tsne_kwargs: Mapping | None = None,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}: choose one of {MODES}")
        self.grid = OccupancyGrid(cell_size)
        self.mode = mode
        self.max_embedded = check_int(
            DEFAULT_MAX_EMBEDDED[mode] if max_embedded is None else max_embedded, "max_embedded",
            minimum=1)
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        self.seed = int(seed)
        self.perplexity = check_positive(perplexity, "perplexity")
        self.placement_iters = check_int(placement_iters, "placement_iters", minimum=0)
        self.standardize = bool(standardize)
        self.tsne_kwargs = dict(tsne_kwargs or {})
        self.history: list[BatchCoverage] = []
        self._n_features: int | None = None
        self._carry: np.ndarray | None = None
        self.reference_map: ReferenceMap | None = None
        if reference is not None:
            if mode != "reference":
                raise ValueError("a reference map or sample only applies to mode='reference'")
            if isinstance(reference, ReferenceMap):
                self.reference_map = reference
            else:
                self.reference_map = self._fit_reference(reference)
            # The map's extent fixes the grid; reference states are not visits, so no votes.
            self.grid.expand(self.reference_map.embedding)

    def _fit_reference(self, states: Any) -> ReferenceMap:
        return ReferenceMap.fit(states, seed=self.seed, perplexity=self.perplexity,
                                standardize=self.standardize, tsne_kwargs=self.tsne_kwargs)

    @property
    def apc(self) -> float:
        """APC after the latest batch."""
        if not self.history:
            raise RuntimeError("no batch added yet")
        return self.history[-1].apc

    def _subsample(self, n: int, batch: int) -> np.ndarray:
        if n <= self.max_embedded:
            return np.arange(n)
        chosen = rng(self.seed, "coverage/subsample", batch).choice(
            n, size=self.max_embedded, replace=False
        )
        return np.sort(chosen)

    def embed(self, states: Any) -> np.ndarray:
        """``"reference"`` mode: 2-D positions (n, 2) of `states` in the reference map."""
        if self.reference_map is None:
            raise RuntimeError("no reference map yet: pass `reference` or add a first batch")
        return self.reference_map.place(states, n_iter=self.placement_iters)

    def add_batch(self, states: Any) -> float:
        """Embed a batch of states (n, d), vote it into the grid, and return the APC after it.

        A batch that needs a t-SNE fit (every batch in per-batch mode, the first in reference
        mode without a map) but holds fewer than `MIN_FIT_POINTS` states is **carried**: nothing
        is embedded, the states are prepended to the next batch, and the record says so
        (``carried`` = the states held back; APC stays as it was, NaN before any fit).
        """
        n_features = self._n_features
        if self.reference_map is not None:
            n_features = self.reference_map.n_features
        states = _check_states(states, "batch", n_features=n_features)
        self._n_features = states.shape[1]
        if self._carry is not None:
            states = np.concatenate([self._carry, states])
            self._carry = None
        batch = len(self.history)
        needs_fit = self.mode == "per-batch" or self.reference_map is None
        if needs_fit and len(states) < MIN_FIT_POINTS:
            self._carry = states
            return self._record(batch, len(states), np.empty(0, np.int64), np.empty((0, 2)),
                                carried=len(states))
        indices = self._subsample(len(states), batch)
        embedding = self._embed_batch(states[indices], batch)
        self.grid.vote(embedding)
        return self._record(batch, len(states), indices, embedding, carried=0)

    def _embed_batch(self, chosen: np.ndarray, batch: int) -> np.ndarray:
        if self.mode == "per-batch":
            mean, scale = _standardizer(chosen, self.standardize)
            embedding, _ = _fit_tsne((chosen - mean) / scale, self.perplexity,
                                     int_seed(self.seed, "coverage/tsne", batch), self.tsne_kwargs)
            return embedding
        if self.reference_map is None:
            warnings.warn(SELF_FITTED, CoverageWarning, stacklevel=3)
            self.reference_map = self._fit_reference(chosen)
            return self.reference_map.embedding
        return self.embed(chosen)

    def _record(self, batch: int, n_states: int, indices: np.ndarray, embedding: np.ndarray,
                carried: int) -> float:
        empty = self.grid.total == 0
        record = BatchCoverage(
            batch=batch, apc=np.nan if empty else self.grid.apc, occupied=self.grid.occupied,
            total=self.grid.total, n_states=n_states, indices=indices, embedding=embedding,
            carried=carried)
        self.history.append(record)
        return record.apc
