"""Start-state selection for coverage maximization, the paper's Algorithm 2.

Each episode's start state is chosen epsilon-greedily in a box ``[low, high]`` of an abstraction
of the state (CartPole: cart position and pole angle):

* explore (probability epsilon): grow a Rapidly-exploring Random Tree one node and start there;
* exploit: start from a small Gaussian perturbation of the best-scoring start so far (ties broken
  at random), the neuroevolution-style mutation the paper borrows;

then ``epsilon *= epsilon_decay`` (paper: 1 and 0.998). `UniformStartSelector` is the control the
paper lacks: starts drawn uniformly from the same box.

Distances, steps and noise are measured in box-normalized coordinates (each dimension scaled to
[0, 1]) so that dimensions of very different ranges weigh alike.

Pure numpy: this module imports no environment.
"""

from __future__ import annotations

import bisect

import numbers
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from replication.validation import check_fraction, check_point, check_positive, check_seed

DEFAULT_STEP = 0.1
"""RRT step (box-normalized). With epsilon decaying by 0.998, about 430 of 1000 episodes explore;
a step of 0.1 reaches the box's edge from its centre in 5 steps, and 430 nodes leave gaps of
about 0.05 in a 2-D box."""

DEFAULT_SIGMA = 0.02
"""Perturbation scale (box-normalized): a small mutation, 2 % of each dimension's range."""

__all__ = ["DEFAULT_STEP", "DEFAULT_SIGMA", "StartSelector", "RRT", "perturb", "Proposal",
           "StartStateSelector", "UniformStartSelector"]


@runtime_checkable
class StartSelector(Protocol):
    """What every start-state method provides (the RRT selector, the uniform control, DESSCA...).

    ``propose()`` returns the next episode's start (d,) inside ``[low, high]``; ``report(start,
    score)`` feeds back the return of the episode that began there; ``history`` lists one
    `Proposal` per call of ``propose`` (where, whether it explored, the epsilon then, its score).
    The training loop, `replication.envs.wrappers.StartStateWrapper` and the engine use only this.

    Example:

        >>> from replication.starts import StartSelector, UniformStartSelector
        >>> isinstance(UniformStartSelector([0, 0], [1, 1], seed=0), StartSelector)
        True
    """

    low: np.ndarray
    high: np.ndarray
    history: list

    def propose(self) -> np.ndarray: ...

    def report(self, start: Any, score: float) -> None: ...


# ----------------------------------------------------------------------------- validation


def _check_box(low: Any, high: Any) -> tuple[np.ndarray, np.ndarray]:
    low = np.atleast_1d(np.asarray(low, dtype=np.float64))
    high = np.atleast_1d(np.asarray(high, dtype=np.float64))
    if low.ndim != 1 or low.shape != high.shape:
        raise ValueError(f"low and high must be 1-D of equal shape, got {low.shape} and {high.shape}")
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        raise ValueError(f"low and high must be finite, got low={low}, high={high}")
    if not np.all(low < high):
        raise ValueError(f"low must be < high in every dimension, got low={low}, high={high}")
    return low, high


def _child(seed: Any, index: int) -> np.random.SeedSequence:
    """The `index`-th child stream of `seed`, the same however often it is asked for."""
    parent = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(
        check_seed(seed)
    )
    return np.random.SeedSequence(parent.entropy, spawn_key=tuple(parent.spawn_key) + (index,))


# ----------------------------------------------------------------------------- RRT


class RRT:
    """A Rapidly-exploring Random Tree in the box [low, high] (d dimensions).

    ``nodes`` (n, d) holds the tree in the box's own units, ``parents`` (n,) the index of each
    node's parent (-1 for the root). `grow` adds one node: it samples a uniform candidate in the
    box, finds the nearest node in normalized coordinates, and steps at most `step` (normalized)
    from it toward the candidate.

    Example:

        >>> from replication.starts import RRT
        >>> tree = RRT(low=[-1, -1], high=[1, 1], step=0.1, root=[0, 0], seed=0)
        >>> node = tree.grow()  # one step from the nearest node toward a uniform sample
        >>> len(tree), bool(abs(node).max() <= 1)
        (2, True)
    """

    def __init__(self, low: Any, high: Any, step: float, root: Any, seed: Any = 0) -> None:
        self.low, self.high = _check_box(low, high)
        self.step = check_positive(step, "step")
        root = check_point(root, self.low, self.high, "root")
        self._span = self.high - self.low
        self._rng = np.random.default_rng(check_seed(seed))
        self._unit = np.empty((64, len(self.low)))  # normalized nodes, grown by doubling
        self._unit[0] = self.normalize(root)
        self._parents = [-1]
        self.last_sample: np.ndarray | None = None
        """The normalized uniform candidate drawn by the latest `grow`."""

    def normalize(self, points: Any) -> np.ndarray:
        """Box coordinates -> [0, 1] coordinates."""
        return (np.asarray(points, dtype=np.float64) - self.low) / self._span

    def denormalize(self, unit: Any) -> np.ndarray:
        """[0, 1] coordinates -> box coordinates."""
        return self.low + np.asarray(unit, dtype=np.float64) * self._span

    def __len__(self) -> int:
        return len(self._parents)

    @property
    def nodes(self) -> np.ndarray:
        return self.denormalize(self._unit[: len(self)])

    @property
    def parents(self) -> np.ndarray:
        return np.asarray(self._parents, dtype=np.int64)

    def nearest(self, unit_point: np.ndarray) -> int:
        """Index of the node nearest to a normalized point."""
        diff = self._unit[: len(self)] - unit_point
        return int(np.argmin(np.einsum("ij,ij->i", diff, diff)))

    def grow(self) -> np.ndarray:
        """Add one node toward a uniform candidate and return it (box units, shape (d,))."""
        sample = self._rng.random(len(self.low))
        self.last_sample = sample
        parent = self.nearest(sample)
        origin = self._unit[parent]
        delta = sample - origin
        distance = float(np.sqrt(delta @ delta))
        if distance > self.step:
            delta *= self.step / distance
        new = np.clip(origin + delta, 0.0, 1.0)
        n = len(self)
        if n == len(self._unit):
            self._unit = np.concatenate([self._unit, np.empty_like(self._unit)])
        self._unit[n] = new
        self._parents.append(parent)
        return self.denormalize(new)


# ----------------------------------------------------------------------------- exploitation


def perturb(
    state: Any, sigma: float, low: Any, high: Any, rng: np.random.Generator
) -> np.ndarray:
    """`state` (d,) plus Gaussian noise of scale `sigma` in normalized units (sigma * (high - low)
    in box units), clipped to the box.

    Example:

        >>> import numpy as np
        >>> from replication.starts import perturb
        >>> start = perturb([0.0, 0.0], sigma=0.02, low=[-1, -1], high=[1, 1], rng=np.random.default_rng(0))
        >>> start.shape, bool(abs(start).max() < 0.2)
        ((2,), True)
    """
    low, high = _check_box(low, high)
    sigma = check_positive(sigma, "sigma")
    state = check_point(state, low, high, "state")
    noisy = state + sigma * (high - low) * rng.standard_normal(len(state))
    return np.clip(noisy, low, high)


# ----------------------------------------------------------------------------- selectors


@dataclass
class Proposal:
    """One proposed start: where, how it was chosen, and the score reported back for it.

    Example:

        >>> from replication.starts import StartStateSelector
        >>> selector = StartStateSelector(low=[-1, -1], high=[1, 1], root=[0, 0], seed=0)
        >>> _ = selector.propose()
        >>> proposal = selector.history[-1]  # a Proposal: where, how chosen, its score when reported
        >>> proposal.explored, proposal.epsilon, proposal.score
        (True, 1.0, None)
    """

    start: np.ndarray
    explored: bool
    epsilon: float
    score: float | None = None


class SelectorBase:
    """Shared bookkeeping: proposals, pending reports, and their validation."""

    def __init__(self, low: Any, high: Any) -> None:
        self.low, self.high = _check_box(low, high)
        self.history: list[Proposal] = []
        self._pending: list[int] = []

    def _record(self, start: np.ndarray, explored: bool, epsilon: float) -> np.ndarray:
        self.history.append(Proposal(start.copy(), explored, epsilon))
        self._pending.append(len(self.history) - 1)
        return start

    def report(self, start: Any, score: float) -> None:
        """Feed back the score (episode return) of an episode that began at a proposed `start`."""
        start = np.atleast_1d(np.asarray(start, dtype=np.float64))
        if isinstance(score, bool) or not isinstance(score, numbers.Real) or not np.isfinite(score):
            raise ValueError(f"score must be a finite number, got {score!r}")
        for position in range(len(self._pending) - 1, -1, -1):
            index = self._pending[position]
            proposal = self.history[index]
            if proposal.start.shape == start.shape and np.array_equal(proposal.start, start):
                proposal.score = float(score)
                del self._pending[position]
                self._scored(index)
                return
        raise ValueError(f"start {start} was not proposed by this selector or is already scored")

    def _scored(self, index: int) -> None:
        """`history[index]` has just been scored (a hook for subclasses)."""

    @property
    def starts(self) -> np.ndarray:
        """All proposed starts, shape (n, d)."""
        return np.asarray([p.start for p in self.history]).reshape(-1, len(self.low))


class StartStateSelector(SelectorBase):
    """Epsilon-greedy start states: RRT exploration, perturbation exploitation (Algorithm 2).

    Parameters
    ----------
    low, high:
        The box of the abstraction (d,).
    root:
        The RRT's first node (d,), e.g. the environment's default start.
    step:
        RRT step length, normalized units.
    sigma:
        Perturbation scale, normalized units.
    epsilon, epsilon_decay:
        Initial exploration probability and its decay per proposal (paper: 1 and 0.998).
    seed:
        Seeds the RRT and the selector's own draws (int or `numpy.random.SeedSequence`).

    Example:

        >>> from replication.starts import StartStateSelector
        >>> selector = StartStateSelector(low=[-2.4, -0.21], high=[2.4, 0.21], root=[0, 0], seed=0)
        >>> start = selector.propose()  # the RRT explores while epsilon is high
        >>> selector.report(start, 35.0)  # the episode's return scores that start
        >>> round(selector.epsilon, 3), selector.history[-1].score
        (0.998, 35.0)
    """

    def __init__(
        self,
        low: Any,
        high: Any,
        root: Any,
        step: float = DEFAULT_STEP,
        sigma: float = DEFAULT_SIGMA,
        epsilon: float = 1.0,
        epsilon_decay: float = 0.998,
        seed: Any = 0,
    ) -> None:
        super().__init__(low, high)
        self.sigma = check_positive(sigma, "sigma")
        self.epsilon = check_fraction(epsilon, "epsilon")
        self.epsilon_decay = check_fraction(epsilon_decay, "epsilon_decay", low_open=True)
        tree_seed, own_seed = (_child(seed, i) for i in range(2))
        self.rrt = RRT(self.low, self.high, step, root, seed=tree_seed)
        self._rng = np.random.default_rng(own_seed)
        self._best_score = -np.inf
        self._ties: list[int] = []  # history indices scored `_best_score`, in history order

    def _scored(self, index: int) -> None:
        score = self.history[index].score
        if score > self._best_score:
            self._best_score, self._ties = score, [index]
        elif score == self._best_score:
            bisect.insort(self._ties, index)

    def _best_start(self) -> np.ndarray | None:
        """A uniformly drawn start among the best-scoring ones (ties in history order). Kept
        incrementally: a scan of the whole history per proposal made a MountainCar run whose
        episodes shrink to a few steps (tens of thousands of them) quadratic in its episodes."""
        if not self._ties:
            return None
        # choice over a count draws exactly as choice over an array of that length
        return self.history[self._ties[int(self._rng.choice(len(self._ties)))]].start

    def propose(self) -> np.ndarray:
        """The next start state (d,); epsilon then decays once."""
        epsilon = self.epsilon
        best = self._best_start()
        explore = best is None or self._rng.random() < epsilon
        if explore:
            start = self.rrt.grow()
        else:
            start = perturb(best, self.sigma, self.low, self.high, self._rng)
        self.epsilon = epsilon * self.epsilon_decay
        return self._record(start, explore, epsilon)


class UniformStartSelector(SelectorBase):
    """Starts drawn uniformly from the box [low, high]: the control for `StartStateSelector`.

    Example:

        >>> from replication.starts import UniformStartSelector
        >>> selector = UniformStartSelector(low=[-1, -1], high=[1, 1], seed=0)
        >>> start = selector.propose()
        >>> bool(((start >= -1) & (start <= 1)).all())
        True
    """

    def __init__(self, low: Any, high: Any, seed: Any = 0) -> None:
        super().__init__(low, high)
        self._rng = np.random.default_rng(check_seed(seed))

    def propose(self) -> np.ndarray:
        start = self.low + (self.high - self.low) * self._rng.random(len(self.low))
        return self._record(start, True, 1.0)
