"""replication.fast.tsne_descent gives openTSNE's maps bit for bit (it is a speed-up, not a variant)."""

import numpy as np
import openTSNE
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from openTSNE.tsne import kl_divergence_bh

from replication.fast import tsne_descent
from replication.coverage import DEFAULT_TSNE, _affinities, _effective_perplexity


def _states(n: int, seed: int, duplicates: bool = False) -> np.ndarray:
    """Standardized 4-D states in a few clusters (like CartPole batches), optionally with exact
    duplicates and a pair 1e-7 apart (below the quad tree's duplicate tolerance)."""
    r = np.random.default_rng(seed)
    centres = r.normal(scale=3.0, size=(4, 4))
    x = centres[r.integers(0, 4, n)] + r.normal(size=(n, 4))
    if duplicates:
        x[r.integers(0, n, n // 5)] = x[0]
        x[1] = x[2] + 1e-7
    return (x - x.mean(0)) / x.std(0)


def _fit(cls, x: np.ndarray, seed: int, **overrides):
    """A fit as `replication.coverage` makes it, with openTSNE's class or ours."""
    perplexity = _effective_perplexity(len(x), 30.0)
    settings_ = {**DEFAULT_TSNE, **overrides}
    embedding = cls(perplexity=perplexity, random_state=seed, **settings_).fit(
        x, affinities=_affinities(x, perplexity, 1))
    return np.asarray(embedding).copy(), embedding.kl_divergence


def _assert_same(x: np.ndarray, seed: int, **overrides) -> None:
    theirs = _fit(openTSNE.TSNE, x, seed, **overrides)
    ours = _fit(tsne_descent.TSNE, x, seed, **overrides)
    assert ours[0].tobytes() == theirs[0].tobytes()
    assert ours[1] == theirs[1]


@pytest.mark.parametrize("n, seed, duplicates", [
    (300, 0, False), (300, 1, True), (300, 2, False), (300, 3, True), (300, 4, False),
    (150, 5, True), (47, 6, False), (12, 7, True), (500, 8, False),
])
def test_fit_is_bitwise_openTSNEs_over_all_375_iterations(n, seed, duplicates):
    _assert_same(_states(n, seed, duplicates), seed)


@settings(max_examples=12, deadline=None)
@given(n=st.integers(10, 120), seed=st.integers(0, 2**16), duplicates=st.booleans())
def test_fit_is_bitwise_openTSNEs_for_any_small_batch(n, seed, duplicates):
    _assert_same(_states(n, seed, duplicates), seed)


def test_one_ulp_in_the_data_changes_the_map_so_the_comparisons_can_fail():
    """A single rounding anywhere changes the result visibly: bitwise agreement above is not
    agreement by tolerance."""
    x = _states(300, 0)
    nudged = x.copy()
    nudged[5, 1] = np.nextafter(nudged[5, 1], np.inf)
    assert _fit(tsne_descent.TSNE, x, 0)[0].tobytes() != _fit(tsne_descent.TSNE, nudged, 0)[0].tobytes()


def test_tree_arrays_that_start_too_small_grow_and_resume_mid_descent(monkeypatch):
    monkeypatch.setattr(tsne_descent, "_capacity", lambda n: 8)
    _assert_same(_states(200, 9, duplicates=True), 9)


@pytest.mark.parametrize("overrides", [
    {"negative_gradient_method": "fft"}, {"dof": 0.7}, {"max_grad_norm": 1.0},
    {"n_components": 1},
])
def test_cases_it_does_not_compile_are_openTSNEs_own(overrides):
    _assert_same(_states(60, 10), 10, **overrides)


def test_identical_states_everywhere_do_not_hang_or_differ():
    x = np.zeros((30, 4))
    x[15:] = 1.0
    _assert_same(x, 11)


def test_only_csr_affinities_take_the_compiled_loop():
    y = np.zeros((5, 2))
    P = sp.random(5, 5, density=0.5, format="csr", random_state=0)
    args = (kl_divergence_bh, 1, None, False, None, False)
    assert tsne_descent._covered(y, P, *args)
    assert not tsne_descent._covered(y, P.tocsc(), *args)
    assert not tsne_descent._covered(y, P.toarray(), *args)


def test_fit_is_bitwise_openTSNEs_at_the_per_batch_size_of_2000_states():
    _assert_same(_states(2000, 12), 12)


def _borderline(seed: int, count: int = 4000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(side, distance, theta) with side within a few ulps of ``theta * sqrt(distance)``:
    where the rounded criterion and its squared form can disagree."""
    r = np.random.default_rng(seed)
    distance = tsne_descent.EPSILON + 10.0 ** r.uniform(-16, 6, count)
    theta = r.choice([0.5, 0.25, 0.8, 1.0, r.uniform(0, 2)], count)
    side = theta * np.sqrt(distance)
    for _ in range(6):
        side = np.where(r.random(count) < 0.5, np.nextafter(side, np.inf), side)
        side = np.where(r.random(count) < 0.5, np.nextafter(side, 0), side)
    return side, distance, theta


@given(seed=st.integers(0, 2**16))
@settings(max_examples=25, deadline=None)
def test_the_barnes_hut_criterion_decides_as_openTSNEs_rounded_expression(seed):
    side, distance, theta = _borderline(seed)
    expected = side / np.sqrt(distance) < theta
    ours = [tsne_descent._summarizes(s, d, t, t * t) for s, d, t in zip(side, distance, theta)]
    assert np.array_equal(ours, expected)
    far = [tsne_descent._summarizes(s * 2.0, d, t, t * t) for s, d, t in zip(side, distance, theta)]
    assert np.array_equal(far, side * 2.0 / np.sqrt(distance) < theta)


def test_squares_alone_would_decide_some_borderline_nodes_otherwise():
    """Why `_summarizes` falls back to the rounded expression: the squared form alone differs."""
    side, distance, theta = _borderline(0, 20000)
    assert ((side * side < theta * theta * distance) != (side / np.sqrt(distance) < theta)).any()


def test_a_negative_theta_is_left_to_openTSNE():
    y, P = np.zeros((5, 2)), sp.random(5, 5, density=0.5, format="csr", random_state=0)
    assert not tsne_descent._covered(y, P, kl_divergence_bh, 1, None, False, None, False, -0.1)


def _gradients(y: np.ndarray, P, theta: float) -> tuple[bytes, bytes]:
    """One gradient of `y`, ours (`_gradient`) and openTSNE's (``kl_divergence_bh``)."""
    capacity = tsne_descent._capacity(len(y))
    tree, stack = tsne_descent._tree_arrays(capacity), np.zeros(capacity, np.int64)
    ours, points = np.zeros_like(y), np.empty(len(y), np.int64)
    assert tsne_descent._gradient(y, P.indptr, P.indices, P.data, theta, tree, stack, ours,
                                  points, True)
    _, theirs = kl_divergence_bh(y, P, 1, {"theta": theta})
    return ours.tobytes(), theirs.tobytes()


def test_nodes_inside_the_criterions_margin_are_decided_as_openTSNE_decides_them():
    """Theta set one ulp either side of point 0's ``side / sqrt(distance)`` for each internal
    node in turn: the squares cannot decide, so `_lanes` leaves it to `_settle` where point 0's
    traversal reaches the node, and must leave it alone where point 0 waits inside a summarized
    subtree while other points visit it. Ours equals openTSNE's at every such theta, and for
    some nodes the two thetas give different gradients (the node is reached, the ulp matters)."""
    x = _states(200, 13)
    P = _affinities(x, _effective_perplexity(len(x), 30.0), 1).P.tocsr()
    y = np.random.default_rng(13).normal(size=(len(x), 2)) * 5
    capacity = tsne_descent._capacity(len(y))
    ctr, com, length, count, leaf, child, order, size, nodes, skip = (
        tsne_descent._tree_arrays(capacity))
    tsne_descent._build_tree(y, ctr, com, length, count, leaf, child)
    m = tsne_descent._thread(com, length, count, leaf, child, np.zeros(capacity, np.int64), order,
                             size, nodes, skip)
    reached = 0
    for row in range(1, m):
        if nodes[row, 2] <= 0:
            continue
        d0, d1 = nodes[row, 0] - y[0, 0], nodes[row, 1] - y[0, 1]
        distance = tsne_descent.EPSILON + d0 * d0
        distance = distance + d1 * d1
        at = nodes[row, 2] / np.sqrt(distance)
        above, below = _gradients(y, P, np.nextafter(at, np.inf)), _gradients(y, P, at)
        assert above[0] == above[1] and below[0] == below[1], f"node row {row}"
        reached += below[1] != above[1]
    assert reached >= 3


def test_a_tree_beyond_the_lanes_int32_rows_is_refused_naming_the_switch(monkeypatch):
    monkeypatch.setattr(tsne_descent, "MAX_ROWS", 100)
    with pytest.raises(ValueError, match="COVERAGE_DRL_NO_REWRITES=1"):
        _fit(tsne_descent.TSNE, _states(50, 9), 9)
