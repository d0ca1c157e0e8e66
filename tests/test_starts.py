"""Tests of replication.starts: RRT invariants, perturbation, the selectors."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from replication.starts import RRT, StartStateSelector, UniformStartSelector, perturb

LOW, HIGH = np.array([-2.4, -0.21]), np.array([2.4, 0.21])

boxes = st.integers(1, 4).flatmap(
    lambda d: st.tuples(
        st.lists(st.floats(-100, 100), min_size=d, max_size=d),
        st.lists(st.floats(0.01, 100), min_size=d, max_size=d),
    )
)


@settings(max_examples=40, deadline=None)
@given(box=boxes, step=st.floats(0.01, 0.5), seed=st.integers(0, 2**31), n=st.integers(1, 60))
def test_rrt_invariants(box, step, seed, n):
    low = np.asarray(box[0])
    high = low + np.asarray(box[1])
    tree = RRT(low, high, step, root=(low + high) / 2, seed=seed)
    for _ in range(n):
        before = tree.normalize(tree.nodes)
        new = tree.grow()
        unit_new = tree.normalize(new)
        parent = tree.parents[-1]
        # the parent is the node nearest to the sample at that time
        distances = np.linalg.norm(before - tree.last_sample, axis=1)
        assert distances[parent] == pytest.approx(distances.min())
        # each new node is within `step` (normalized) of its parent
        assert np.linalg.norm(unit_new - before[parent]) <= step + 1e-9
    nodes = tree.nodes
    assert nodes.shape == (n + 1, len(low)) and tree.parents.shape == (n + 1,)
    assert np.all(nodes >= low - 1e-9) and np.all(nodes <= high + 1e-9)
    assert tree.parents[0] == -1 and np.all(tree.parents[1:] < np.arange(1, n + 1))


def test_rrt_dispersion_shrinks_as_it_grows():
    tree = RRT(LOW, HIGH, 0.1, root=[0, 0], seed=0)
    probes = np.random.default_rng(1).random((2000, 2))

    def dispersion():
        unit = tree.normalize(tree.nodes)
        return np.sqrt(((probes[:, None, :] - unit[None]) ** 2).sum(-1)).min(1).max()

    values = []
    for size in (10, 50, 200, 800):
        while len(tree) < size:
            tree.grow()
        values.append(dispersion())
    assert all(a > b for a, b in zip(values, values[1:])), values
    assert values[-1] < 0.1


def test_rrt_same_seed_same_tree():
    trees = [RRT(LOW, HIGH, 0.1, root=[0, 0], seed=5) for _ in range(3)]
    for tree in trees:
        for _ in range(100):
            tree.grow()
    assert np.array_equal(trees[0].nodes, trees[1].nodes)
    assert np.array_equal(trees[0].parents, trees[1].parents)
    other = RRT(LOW, HIGH, 0.1, root=[0, 0], seed=6)
    for _ in range(100):
        other.grow()
    assert not np.array_equal(trees[0].nodes, other.nodes)


def test_rrt_weighs_dimensions_alike():
    tree = RRT(LOW, HIGH, 0.05, root=[0, 0], seed=0)
    for _ in range(400):
        tree.grow()
    spread = (tree.nodes.max(0) - tree.nodes.min(0)) / (HIGH - LOW)
    assert np.all(spread > 0.9)


def test_perturb_is_small_and_clipped():
    rng = np.random.default_rng(0)
    state = np.array([2.39, 0.0])
    samples = np.array([perturb(state, 0.01, LOW, HIGH, rng) for _ in range(2000)])
    assert np.all(samples <= HIGH) and np.all(samples >= LOW)
    assert samples[:, 0].max() == HIGH[0]  # some noise pushed past the edge and was clipped
    assert np.std(samples[:, 1]) == pytest.approx(0.01 * 0.42, rel=0.1)


def test_epsilon_decays_once_per_proposal():
    sel = StartStateSelector(LOW, HIGH, [0, 0], step=0.1, sigma=0.02, epsilon_decay=0.99)
    for n in range(1, 301):
        start = sel.propose()
        sel.report(start, float(n % 7))
        assert sel.epsilon == pytest.approx(0.99**n)
    assert [p.epsilon for p in sel.history[:3]] == pytest.approx([1.0, 0.99, 0.99**2])
    explored = np.array([p.explored for p in sel.history])
    assert explored[:20].mean() > explored[-50:].mean()


def test_explores_before_any_score():
    sel = StartStateSelector(LOW, HIGH, [0, 0], step=0.1, sigma=0.02, epsilon=0.0)
    for _ in range(5):
        sel.propose()
    assert all(p.explored for p in sel.history)
    assert len(sel.rrt) == 6


def test_epsilon_zero_exploits_the_argmax():
    sel = StartStateSelector(LOW, HIGH, [0, 0], step=0.1, sigma=1e-3, epsilon=0.0, seed=1)
    first = sel.propose()
    sel.report(first, 10.0)
    for _ in range(50):
        start = sel.propose()
        assert not sel.history[-1].explored
        # a perturbation of the best start so far, which only ever moves by a small step
        best = max((p for p in sel.history if p.score is not None), key=lambda p: p.score)
        assert np.all(np.abs(start - best.start) < 0.01 * (HIGH - LOW))
        sel.report(start, 0.0)  # worse than the first: the argmax stays put
    assert np.all(np.abs(sel.starts - first) < 0.01 * (HIGH - LOW))


def test_ties_are_broken_at_random():
    sel = StartStateSelector(LOW, HIGH, [0, 0], step=0.3, sigma=1e-4, epsilon=1.0, seed=3)
    tied = []
    for _ in range(4):
        start = sel.propose()
        sel.report(start, 5.0)
        tied.append(start)
    sel.epsilon = 0.0
    parents = set()
    for _ in range(200):
        start = sel.propose()
        parents.add(int(np.argmin([np.linalg.norm(start - t) for t in tied])))
        sel.report(start, -1.0)
    assert parents == {0, 1, 2, 3}


def test_report_checks_its_start_and_score():
    sel = StartStateSelector(LOW, HIGH, [0, 0], step=0.1, sigma=0.02)
    start = sel.propose()
    with pytest.raises(ValueError, match="not proposed"):
        sel.report(start + 1e-3, 1.0)
    with pytest.raises(ValueError, match="score"):
        sel.report(start, float("nan"))
    sel.report(start, 3.0)
    assert sel.history[0].score == 3.0
    with pytest.raises(ValueError, match="already scored"):
        sel.report(start, 3.0)


def test_selector_is_reproducible():
    def run(seed):
        sel = StartStateSelector(LOW, HIGH, [0, 0], step=0.1, sigma=0.02, seed=seed)
        for i in range(200):
            sel.report(sel.propose(), float(i % 5))
        return sel.starts

    assert np.array_equal(run(4), run(4))
    assert not np.array_equal(run(4), run(5))


def test_uniform_selector_fills_the_box():
    sel = UniformStartSelector(LOW, HIGH, seed=0)
    starts = np.array([sel.propose() for _ in range(2000)])
    assert np.all(starts >= LOW) and np.all(starts <= HIGH)
    assert np.allclose(starts.mean(0), 0, atol=0.05 * (HIGH - LOW))
    sel.report(starts[5], 2.0)
    assert sel.history[5].score == 2.0


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"low": [1, 0], "high": [0, 1]}, ValueError, "low must be < high"),
        ({"low": [0, 0], "high": [1, np.inf]}, ValueError, "finite"),
        ({"low": [0, 0, 0], "high": [1, 1]}, ValueError, "equal shape"),
        ({"root": [5, 0]}, ValueError, "outside the box"),
        ({"root": [0]}, ValueError, "root must have shape"),
        ({"step": 0}, ValueError, "step"),
        ({"step": "big"}, TypeError, "step"),
        ({"sigma": -1}, ValueError, "sigma"),
        ({"epsilon": 1.5}, ValueError, "epsilon must lie"),
        ({"epsilon_decay": 0}, ValueError, "epsilon_decay"),
        ({"epsilon_decay": 1.01}, ValueError, "epsilon_decay"),
        ({"seed": -3}, ValueError, "seed"),
    ],
)
def test_bad_selector_arguments(kwargs, error, match):
    args = {"low": LOW, "high": HIGH, "root": [0, 0], "step": 0.1, "sigma": 0.02, **kwargs}
    with pytest.raises(error, match=match):
        StartStateSelector(**args)


def _scan_best_start(selector: StartStateSelector) -> np.ndarray | None:
    """The definition: a uniform draw among the scored proposals with the top score, in history
    order (the whole history scanned, as the selector once did on every proposal)."""
    scored = [p for p in selector.history if p.score is not None]
    if not scored:
        return None
    scores = np.array([p.score for p in scored])
    best = np.flatnonzero(scores == scores.max())
    return scored[int(selector._rng.choice(best))].start


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scores=st.lists(st.integers(-3, 0), min_size=1, max_size=80),
       lag=st.integers(0, 3), order=st.randoms(use_true_random=False))
def test_the_incremental_best_start_draws_as_the_full_scan(seed, scores, lag, order):
    # two selectors on the same seed; reports arrive up to `lag` proposals late, in any order
    fast, slow = (StartStateSelector([0, 0], [1, 1], root=[0.5, 0.5], epsilon=0.5, seed=seed)
                  for _ in range(2))
    slow._best_start = lambda: _scan_best_start(slow)
    pending = []
    for score in scores:
        a, b = fast.propose(), slow.propose()
        assert np.array_equal(a, b)
        pending.append((a, float(score)))
        if len(pending) > lag:
            start, value = pending.pop(order.randrange(len(pending)))
            fast.report(start, value)
            slow.report(start, value)
    assert fast._rng.random() == slow._rng.random()  # the same draws were made
