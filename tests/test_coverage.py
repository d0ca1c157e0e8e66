"""Tests of replication.coverage: the grid, APC, the tracker's modes and its input checks."""

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from replication.coverage import (
    MIN_FIT_POINTS,
    CoverageTracker,
    CoverageWarning,
    OccupancyGrid,
    ReferenceMap,
    approximate_pseudo_coverage,
)


def test_dense_square_has_apc_near_one():
    points = np.random.default_rng(0).uniform(0, 10, size=(20_000, 2))
    assert approximate_pseudo_coverage(points, 1.0) > 0.99


def test_points_on_a_line_have_small_apc():
    t = np.linspace(0, 10, 2_000)
    apc = approximate_pseudo_coverage(np.c_[t, t], 0.5)
    # the diagonal crosses about 2 of each row's 21 cells
    assert apc < 0.15


def test_two_far_clusters_have_small_apc():
    r = np.random.default_rng(1)
    points = np.r_[r.uniform(0, 1, (500, 2)), r.uniform(99, 100, (500, 2))]
    assert approximate_pseudo_coverage(points, 1.0) < 0.01


def test_single_point_is_full_coverage():
    assert approximate_pseudo_coverage([[3.0, 4.0]], 1.0) == 1.0


def test_grid_counts_and_extent():
    grid = OccupancyGrid(1.0).vote([[0, 0], [0.5, 0.5]]).vote([[3.2, -2]])
    assert (grid.occupied, grid.total) == (2, 12)
    assert grid.extent == (0.0, 4.0, -2.0, 1.0)
    counts = grid.counts()
    assert counts.shape == (3, 4) and counts.sum() == 3 and counts[2, 0] == 2


def test_expand_grows_without_voting():
    grid = OccupancyGrid(1.0).expand([[0, 0], [9.5, 9.5]])
    assert grid.occupied == 0 and grid.total == 100 and grid.apc == 0.0
    grid.vote([[0.5, 0.5]])
    assert grid.apc == pytest.approx(0.01)


def test_empty_grid_refuses_to_report():
    with pytest.raises(RuntimeError, match="empty"):
        OccupancyGrid(1.0).apc


dyadic = st.integers(-4096, 4096).map(lambda i: i / 64)


@settings(max_examples=60, deadline=None)
@given(
    batches=st.lists(
        st.lists(st.tuples(dyadic, dyadic), min_size=1, max_size=30), min_size=1, max_size=5
    ),
    cell=st.sampled_from([0.25, 0.5, 1.0, 3.0]),
)
def test_growing_the_grid_never_loses_a_vote(batches, cell):
    grid = OccupancyGrid(cell)
    seen = 0
    for batch in batches:
        occupied_before = grid.occupied
        grid.vote(batch)
        seen += len(batch)
        assert grid.counts().sum() == seen
        assert grid.occupied >= occupied_before
        assert 0 < grid.apc <= 1
    # the grid spans every point voted so far
    everything = np.asarray([p for b in batches for p in b])
    xmin, xmax, ymin, ymax = grid.extent
    assert np.all((everything[:, 0] >= xmin) & (everything[:, 0] < xmax))
    assert np.all((everything[:, 1] >= ymin) & (everything[:, 1] < ymax))


@settings(max_examples=60, deadline=None)
@given(
    points=st.lists(st.tuples(dyadic, dyadic), min_size=1, max_size=50),
    shift=st.tuples(dyadic, dyadic),
    cell=st.sampled_from([0.25, 0.5, 1.0, 2.0]),
)
def test_shifting_all_points_keeps_apc(points, shift, cell):
    points = np.asarray(points)
    assert approximate_pseudo_coverage(points + np.asarray(shift), cell) == (
        approximate_pseudo_coverage(points, cell)
    )


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros((3, 3)), "shape"),
        (np.zeros(4), "shape"),
        (np.zeros((0, 2)), "empty"),
        ([[0.0, np.nan]], "non-finite"),
        ([[0.0, np.inf]], "non-finite"),
        ([["a", "b"]], "numeric"),
    ],
)
def test_bad_points_raise(bad, match):
    with pytest.raises(ValueError, match=match):
        approximate_pseudo_coverage(bad, 1.0)


@pytest.mark.parametrize("cell", [0, -1.0, np.nan, np.inf])
def test_bad_cell_size_raises_value_error(cell):
    with pytest.raises(ValueError, match="cell_size"):
        OccupancyGrid(cell)


@pytest.mark.parametrize("cell", ["1", None, True])
def test_non_numeric_cell_size_raises_type_error(cell):
    with pytest.raises(TypeError, match="cell_size"):
        OccupancyGrid(cell)


# ----------------------------------------------------------------------------- tracker


def blobs(n, seed, dims=4, centers=3):
    r = np.random.default_rng(seed)
    c = r.normal(scale=5, size=(centers, dims))
    return c[r.integers(centers, size=n)] + r.normal(size=(n, dims))


@pytest.mark.parametrize("mode", ["reference", "per-batch"])
def test_same_seed_same_apc(mode):
    batches = [blobs(300, 0), blobs(300, 1)]
    runs = []
    for _ in range(2):
        tracker = CoverageTracker(2.0, mode=mode, seed=7)
        runs.append([tracker.add_batch(b) for b in batches])
        embedding = tracker.history[-1].embedding
    assert runs[0] == runs[1]
    assert np.all(np.isfinite(embedding))


def test_history_records_each_batch():
    tracker = CoverageTracker(2.0, max_embedded=200, seed=0)
    for seed in range(3):
        tracker.add_batch(blobs(500, seed))
    assert [h.batch for h in tracker.history] == [0, 1, 2]
    last = tracker.history[-1]
    assert last.n_states == 500 and last.embedding.shape == (200, 2)
    assert np.all(np.diff(last.indices) > 0) and last.indices.max() < 500
    assert last.apc == tracker.apc == last.occupied / last.total
    # accumulated: occupied cells never decrease
    assert all(a.occupied <= b.occupied for a, b in zip(tracker.history, tracker.history[1:]))


def test_subsample_depends_on_seed():
    a = CoverageTracker(2.0, max_embedded=50, seed=0)
    b = CoverageTracker(2.0, max_embedded=50, seed=1)
    states = blobs(400, 3)
    a.add_batch(states)
    b.add_batch(states)
    assert not np.array_equal(a.history[0].indices, b.history[0].indices)


def test_reference_mode_places_the_same_state_in_the_same_cell():
    reference = blobs(400, 0)
    tracker = CoverageTracker(2.0, seed=0, reference=reference)
    assert tracker.grid.occupied == 0 and tracker.grid.total > 0  # the map fixes the lattice
    batch = blobs(100, 5)
    first = tracker.embed(batch)
    tracker.add_batch(batch)
    assert np.array_equal(tracker.history[0].embedding, first)
    occupied = tracker.grid.occupied
    tracker.add_batch(batch)  # the same states again: no new cell
    assert tracker.grid.occupied == occupied


def test_reference_map_rebuilt_from_arrays_places_identically():
    fitted = ReferenceMap.fit(blobs(300, 0), seed=3)
    rebuilt = ReferenceMap.from_arrays(**fitted.to_arrays())
    new = blobs(50, 9)
    assert np.array_equal(fitted.place(new), rebuilt.place(new))
    assert np.allclose(fitted.place(new, n_iter=5), rebuilt.place(new, n_iter=5))


@pytest.mark.parametrize("n_reference", [20, 60, 400])
def test_median_placement_equals_opentsne_prepare_partial(n_reference):
    # 20 and 60 states: the map's perplexity is lowered and the neighbour query is capped by the
    # map's size; duplicated states make ties, which must resolve as openTSNE resolves them
    reference = blobs(n_reference, 0)
    fitted = ReferenceMap.fit(np.concatenate([reference, reference[:5]]), seed=1)
    new = np.concatenate([blobs(200, 4), reference[:10]])
    for m in (fitted, ReferenceMap.from_arrays(**fitted.to_arrays())):
        x = (new - m.mean) / m.scale
        k = min(25, len(m.states))
        expected = np.array(m._tsne.prepare_partial(x, initialization="median", k=k), dtype=np.float64)
        assert np.array_equal(m.place(new), expected)


def _spy_on_opentsne_query(m, monkeypatch):
    index, asked = m._tsne.affinities.knn_index, []
    query = index.query
    monkeypatch.setattr(index, "query", lambda x, k: asked.append(len(x)) or query(x, k))
    return asked


def test_median_placement_finds_neighbours_with_scipy_and_ties_with_opentsne(monkeypatch):
    # 30 copies of one state: a new state near it may have copies as its 25th and 26th nearest,
    # at the same distance, a tie that only openTSNE's own query may break (the state itself:
    # at distance 0); the other rows take scipy's tree
    reference = blobs(400, 0)
    fitted = ReferenceMap.fit(np.concatenate([reference, np.repeat(reference[:1], 30, 0)]), seed=1)
    new = np.concatenate([blobs(300, 4), reference[:1], reference[1:3]])
    expected = np.array(fitted._tsne.prepare_partial((new - fitted.mean) / fitted.scale,
                                                     initialization="median", k=25))
    asked = _spy_on_opentsne_query(fitted, monkeypatch)
    assert np.array_equal(fitted.place(new), expected)
    assert len(asked) == 1 and 1 <= asked[0] < len(new) / 2


def test_median_placement_of_a_brute_force_index_is_openTSNE_query(monkeypatch):
    # more than 15 features: sklearn searches by brute force, whose distances are expanded dot
    # products, so nothing is taken from scipy's tree
    fitted = ReferenceMap.fit(blobs(300, 0, dims=20), seed=0)
    new = blobs(50, 1, dims=20)
    expected = np.array(fitted._tsne.prepare_partial((new - fitted.mean) / fitted.scale,
                                                     initialization="median", k=25))
    asked = _spy_on_opentsne_query(fitted, monkeypatch)
    assert np.array_equal(fitted.place(new), expected) and asked == [50]


def test_standardization_uses_reference_statistics():
    reference = blobs(300, 0) * np.array([1, 1, 100, 0.01])
    m = ReferenceMap.fit(reference, seed=0)
    assert np.allclose(m.mean, reference.mean(0)) and np.allclose(m.scale, reference.std(0))
    raw = ReferenceMap.fit(reference, seed=0, standardize=False)
    assert np.all(raw.mean == 0) and np.all(raw.scale == 1)


def test_constant_component_is_only_centred():
    states = blobs(100, 0)
    states[:, 2] = 1.0
    m = ReferenceMap.fit(states, seed=0)
    assert m.scale[2] == 1.0 and np.all(np.isfinite(m.embedding))


def test_small_batch_lowers_perplexity():
    tracker = CoverageTracker(2.0, mode="per-batch", seed=0)
    assert 0 < tracker.add_batch(blobs(MIN_FIT_POINTS, 0)) <= 1


def test_batch_too_small_for_a_fit_is_carried_into_the_next_batch():
    tracker = CoverageTracker(2.0, mode="per-batch", seed=0)
    first, second = blobs(MIN_FIT_POINTS - 4, 0), blobs(20, 1)
    assert np.isnan(tracker.add_batch(first))
    carried = tracker.history[-1]
    assert carried.carried == len(first) and carried.embedding.shape == (0, 2)
    assert carried.total == 0
    apc = tracker.add_batch(second)
    after = tracker.history[-1]
    assert 0 < apc <= 1 and after.carried == 0
    assert after.n_states == len(first) + len(second) and len(after.embedding) == after.n_states
    # the same states in one batch give the same fit size
    whole = CoverageTracker(2.0, mode="per-batch", seed=0)
    whole.add_batch(np.r_[first, second])
    assert whole.history[-1].n_states == after.n_states


def test_reference_map_needs_enough_reference_states():
    with pytest.raises(ValueError, match="at least"):
        CoverageTracker(2.0, reference=blobs(5, 0))


def test_small_batch_can_be_placed_into_a_reference_map():
    tracker = CoverageTracker(2.0, seed=0, reference=blobs(200, 0))
    assert 0 < tracker.add_batch(blobs(3, 1)) <= 1


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"mode": "paper"}, ValueError, "unknown mode"),
        ({"max_embedded": 0}, ValueError, "max_embedded"),
        ({"max_embedded": 2.5}, TypeError, "max_embedded"),
        ({"seed": -1}, ValueError, "seed"),
        ({"perplexity": 0}, ValueError, "perplexity"),
        ({"placement_iters": -2}, ValueError, "placement_iters"),
        ({"mode": "per-batch", "reference": np.zeros((20, 4))}, ValueError, "reference"),
    ],
)
def test_bad_tracker_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        CoverageTracker(1.0, **kwargs)


@pytest.mark.parametrize(
    "batch, match",
    [
        (np.zeros((0, 4)), "empty"),
        (np.zeros(4), "shape"),
        (np.full((20, 4), np.nan), "non-finite"),
    ],
)
def test_bad_batches_raise(batch, match):
    with pytest.raises(ValueError, match=match):
        CoverageTracker(1.0).add_batch(batch)


def test_later_batch_must_match_components():
    tracker = CoverageTracker(2.0, seed=0)
    tracker.add_batch(blobs(50, 0, dims=4))
    with pytest.raises(ValueError, match="4 components"):
        tracker.add_batch(blobs(50, 0, dims=5))


def test_a_tracker_that_fits_its_own_map_warns_that_it_cannot_compare_runs():
    with pytest.warns(CoverageWarning, match="give each tracker the same reference="):
        CoverageTracker(2.0, seed=0).add_batch(blobs(200, 0))
    shared = ReferenceMap.fit(blobs(300, 0), seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for seed in (1, 2):  # two runs on one map: comparable, so nothing to say
            CoverageTracker(2.0, seed=0, reference=shared).add_batch(blobs(200, seed))
        CoverageTracker(2.0, mode="per-batch", seed=0).add_batch(blobs(200, 0))
