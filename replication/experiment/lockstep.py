"""The training loop: N seeds of a task stepped in lockstep by one learner, with per-episode hooks.

`run_lockstep` is the whole loop, readable top to bottom: act, step the task, store the
transition, close finished episodes (hooks), drop finished seeds, learn. What is not learning
lives in hooks:

* a `StartSource` chooses every episode's start and hears its return (`SelectorStarts` wraps one
  `replication.starts.StartSelector` per seed; `DefaultStarts` keeps the env's own starts);
* `EpisodeHook` observers see every step and every finished episode (`StateRecorder` keeps the
  visited states of every k episodes with Q(s, first action) for APC).

A run's budget is episodes, env steps, or both: every seed trains until it has finished
``episodes`` episodes or, with ``max_steps``, until the learner has taken ``max_steps`` env steps
(active seeds step together, so each active seed's own step count is the learner's ``t``),
whichever comes first. A seed that is done stops acting and learning, and its final weights are
kept at that moment; an episode cut by the step budget is not recorded (hooks hear
``on_run_end`` instead).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np

from replication.seeding import rng
from replication.validation import Registry

__all__ = ["Learner", "LearnerSpec", "register_learner", "learner_spec", "learners",
           "StartSource", "EpisodeHook", "DefaultStarts", "SelectorStarts", "StateRecorder",
           "Snapshots", "LockstepResult", "run_lockstep"]


class Learner(Protocol):
    """What the loop needs of a learner for N seeds (see `replication.dqn.StackedDQN`)."""

    epsilon: float

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray: ...
    def observe(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
                next_obs: np.ndarray, terminated: np.ndarray) -> None: ...
    def keep(self, active: np.ndarray) -> None: ...
    def learn(self, active: np.ndarray) -> None: ...
    def seed_params(self, i: int) -> Any: ...


@dataclass(frozen=True)
class LearnerSpec:
    """A registered learner: how to build one for N seeds, and how to read its Q-values.

    Example:

        >>> from replication.experiment.registries import learner_spec
        >>> spec = learner_spec("dqn")  # a LearnerSpec: how to make N seeds' learner, and its Q-values
        >>> callable(spec.make) and callable(spec.q_values)
        True
    """

    make: Callable[[list[int], int, int, Any], Learner]
    """``(seeds, obs_dim, n_actions, dqn config) -> Learner`` (the config is
    ``TrainConfig.dqn``; a learner that needs none ignores it)."""
    q_values: Callable[[Any, np.ndarray], np.ndarray]
    """``(one seed's params, states (n, d)) -> Q-values (n, actions)``, stored beside the
    visited states (`StateRecorder`)."""


_LEARNERS = Registry("learner")


def register_learner(name: str, make: Callable[[list[int], int, int, Any], Learner],
                     q_values: Callable[[Any, np.ndarray], np.ndarray]) -> None:
    """Make `name` a value of ``TrainConfig.learner``; a name is registered once.

    Example:

        >>> from replication.experiment.registries import learner_spec, learners, register_learner
        >>> dqn = learner_spec("dqn")
        >>> register_learner("my-dqn", dqn.make, dqn.q_values)  # any N-seed learner
        >>> "my-dqn" in learners()
        True
    """
    _LEARNERS.add(name, LearnerSpec(make, q_values))


def learners() -> tuple[str, ...]:
    """The registered learners' names (``dqn`` first).

    Example:

        >>> from replication.experiment.registries import learners
        >>> "dqn" in learners()
        True
    """
    return _LEARNERS.names()


def learner_spec(name: str) -> LearnerSpec:
    """The registered learner `name`, or a ValueError naming the registered ones.

    Example:

        >>> from replication.experiment.registries import learner_spec
        >>> try:
        ...     learner_spec("ppo-from-mars")
        ... except ValueError as err:
        ...     print(str(err)[:28])
        unknown learner 'ppo-from-ma
    """
    return _LEARNERS.lookup(name)


def _stacked_dqn(seeds: list[int], obs_dim: int, n_actions: int, dqn: Any) -> Learner:
    from replication.dqn import StackedDQN

    return StackedDQN(seeds, obs_dim, n_actions, dqn)


def _dqn_q_values(params: Any, states: np.ndarray) -> np.ndarray:
    from replication.dqn import q_values

    return q_values(params, states)


register_learner("dqn", _stacked_dqn, _dqn_q_values)


class StartSource(Protocol):
    """Chooses the start of seed `i`'s next episode and hears back how it went."""

    def propose(self, i: int) -> tuple[np.ndarray | None, dict]:
        """A start (None: the env's own) and fields recorded with the episode."""

    def report(self, i: int, start: np.ndarray, score: float) -> None: ...


class EpisodeHook(Protocol):
    """An observer of the loop."""

    def on_step(self, obs: np.ndarray, active: np.ndarray) -> None:
        """`obs` (N, d): the observations the active seeds acted on."""

    def on_episode_end(self, i: int, episode: int, learner: Learner) -> None:
        """Seed `i` finished its `episode`-th episode (1-based); `learner` as it is now."""

    def on_run_end(self, i: int, episodes: int, learner: Learner) -> None:
        """Seed `i` stopped on the step budget after `episodes` finished episodes (its
        unfinished episode is dropped)."""

    def on_learned(self, learner: Learner, active: np.ndarray, done: np.ndarray) -> None:
        """The learner has taken ``learner.t`` env steps and learned from them (end of a loop
        iteration); `active`: the seeds still training; `done` (N,): each seed's finished
        episodes."""


class DefaultStarts:
    """Every episode from the env's own start distribution."""

    def propose(self, i: int) -> tuple[None, dict]:
        return None, {"explored": None, "start_epsilon": np.nan}

    def report(self, i: int, start: np.ndarray, score: float) -> None:
        raise RuntimeError("DefaultStarts proposes no start to report on")


class SelectorStarts:
    """One start selector per seed (a None entry: that seed keeps the env's own starts).

    Also an `EpisodeHook`: a selector with an ``observe(states)`` method (DESSCA) is fed, at
    each episode's end, the abstraction (``abstraction(i)``, e.g. ``task.abstraction``) of the
    states its seed visited in that episode."""

    def __init__(self, selectors: list[Any],
                 abstraction: Callable[[int], np.ndarray] | None = None) -> None:
        self.selectors = selectors
        self._abstraction = abstraction
        self._observing = [i for i, s in enumerate(selectors)
                           if callable(getattr(s, "observe", None))]
        if self._observing and abstraction is None:
            raise ValueError("selectors that observe visited states need an abstraction")
        self._visited: dict[int, list[np.ndarray]] = {i: [] for i in self._observing}

    @property
    def observes(self) -> bool:
        return bool(self._observing)

    def on_step(self, obs: np.ndarray, active: np.ndarray) -> None:
        for i in self._observing:
            if active[i]:
                self._visited[i].append(self._abstraction(i))

    def on_episode_end(self, i: int, episode: int, learner: Any) -> None:
        if i in self._visited:
            self.selectors[i].observe(np.asarray(self._visited[i]))
            self._visited[i] = []

    def on_run_end(self, i: int, episodes: int, learner: Any) -> None:
        self._visited.pop(i, None)

    def on_learned(self, learner: Any, active: np.ndarray, done: np.ndarray) -> None:
        pass

    def propose(self, i: int) -> tuple[np.ndarray | None, dict]:
        selector = self.selectors[i]
        if selector is None:
            return DefaultStarts().propose(i)
        start = selector.propose()
        last = selector.history[-1]
        return start, {"explored": bool(last.explored), "start_epsilon": float(last.epsilon)}

    def report(self, i: int, start: np.ndarray, score: float) -> None:
        self.selectors[i].report(start, score)


class _VisitedStates:
    """Each seed's visited states since its last batch, rows of one growing (N, capacity, d)
    array: a step writes every active seed's row in one vectorized assignment, not a Python
    append per seed and step."""

    def __init__(self, n: int) -> None:
        self.count = np.zeros(n, dtype=np.int64)
        self._rows: np.ndarray | None = None

    def append(self, obs: np.ndarray, seeds: np.ndarray) -> None:
        if self._rows is None:
            self._rows = np.zeros((len(self.count), 256, obs.shape[1]), dtype=obs.dtype)
        at = self.count[seeds]
        if len(at) and at.max() >= self._rows.shape[1]:
            grown = np.zeros((len(self.count), 2 * self._rows.shape[1], self._rows.shape[2]),
                             dtype=self._rows.dtype)
            grown[:, :self._rows.shape[1]] = self._rows
            self._rows = grown
        self._rows[seeds, at] = obs[seeds]
        self.count[seeds] += 1

    def take(self, i: int) -> np.ndarray:
        """Seed `i`'s states (float64, in visiting order); it starts afresh."""
        n, self.count[i] = self.count[i], 0
        if self._rows is None or n == 0:
            return np.zeros((0, 0 if self._rows is None else self._rows.shape[2]))
        return self._rows[i, :n].astype(np.float64)


class StateRecorder:
    """Every `k` episodes (and at a run's last episode), each seed keeps a seeded subsample of
    at most `states_per_batch` of the states it visited in them, with Q(s, first action) under its
    network at that moment. ``batches``: one dict per batch (index, episode, states, q_first_action;
    with ``record_steps`` also ``step``, each state's step in its episode, 0 for the start state,
    so that coverage by the agent can leave out where the episodes were started; with
    ``record_episodes`` also ``state_episode``, each state's own episode, to join it with that
    episode's start).

    With ``k_steps`` a batch is instead every `k_steps` env steps (the states visited in them,
    an unfinished episode's included; the remainder at the step budget), labelled by the seed's
    finished episodes then: so that under a step budget every method stores as many states per
    step, however short its episodes (by episodes, a method whose episodes shrink to a few steps
    would keep all its states and others a subsample).
    """

    def __init__(self, seeds: list[int], k: int, episodes: int, states_per_batch: int,
                 q_values: Callable[[Any, np.ndarray], np.ndarray], k_steps: int = 0,
                 record_steps: bool = False, record_episodes: bool = False) -> None:
        self.seeds, self.k, self.episodes, self.k_steps = list(seeds), k, episodes, k_steps
        self.states_per_batch, self._q_values = states_per_batch, q_values
        self._visited = _VisitedStates(len(seeds))
        # with record_steps, each stored state's step in its episode (0: the start state)
        self._steps = _VisitedStates(len(seeds)) if record_steps else None
        self._step = np.zeros(len(seeds), dtype=np.int64)
        self._own = _VisitedStates(len(seeds)) if record_episodes else None
        self._episode = np.ones(len(seeds), dtype=np.int64)  # seed i's current episode
        self._closed = [0] * len(seeds)  # states of seed i's finished, unflushed episodes
        self._last = [0] * len(seeds)  # seed i's last flushed episode
        self._flushed = [False] * len(seeds)
        self.batches: list[dict] = []

    def on_step(self, obs: np.ndarray, active: np.ndarray) -> None:
        seeds = np.flatnonzero(active)
        self._visited.append(obs, seeds)
        if self._steps is not None:
            self._steps.append(self._step[:, None], seeds)
        if self._own is not None:
            self._own.append(self._episode[:, None], seeds)
        self._step[seeds] += 1

    def on_episode_end(self, i: int, episode: int, learner: Learner) -> None:
        self._step[i], self._episode[i] = 0, episode + 1
        self._closed[i] = int(self._visited.count[i])
        if not self.k_steps and (episode % self.k == 0 or episode == self.episodes):
            self._flush(i, episode, learner)
        elif self.k_steps and episode == self.episodes and self._visited.count[i]:
            self._flush(i, episode, learner)  # the episode budget ended it between batches

    def on_learned(self, learner: Learner, active: np.ndarray, done: np.ndarray) -> None:
        if self.k_steps and learner.t % self.k_steps == 0:
            for i in np.flatnonzero(active):
                self._flush(int(i), int(done[i]), learner)

    def on_run_end(self, i: int, episodes: int, learner: Learner) -> None:
        """A step-budget end: the finished episodes since the last batch make a last batch (by
        steps: the states since the last batch, if an episode finished in them; the states of
        the cut episode alone are dropped, as that episode is)."""
        if not self.k_steps or episodes == self._last[i]:
            self._visited.count[i] = self._closed[i]
            for extra in (self._steps, self._own):
                if extra is not None:
                    extra.count[i] = self._closed[i]
        if episodes > self._last[i]:
            self._flush(i, episodes, learner)

    def _flush(self, i: int, episode: int, learner: Learner) -> None:
        if self._flushed[i] and episode == self._last[i]:
            raise ValueError(f"k_steps={self.k_steps}: seed {self.seeds[i]} finished no episode "
                             f"since its last batch (episode {episode}); batches are labelled by "
                             "episode, so k_steps must exceed the longest episode")
        self._flushed[i] = True
        states = self._visited.take(i)
        extras = {name: column.take(i)[:, 0].astype(np.int64)
                  for name, column in (("step", self._steps), ("state_episode", self._own))
                  if column is not None}
        self._closed[i], self._last[i] = 0, episode
        if len(states) > self.states_per_batch:
            pick = np.sort(rng(self.seeds[i], "dqn/states", episode).choice(
                len(states), size=self.states_per_batch, replace=False))
            states = states[pick]
            extras = {name: column[pick] for name, column in extras.items()}
        q = self._q_values(learner.seed_params(i), states)[:, 0]
        batch = {"index": i, "seed": self.seeds[i], "episode": episode, "states": states,
                 "q_first_action": q, **extras}
        self.batches.append(batch)


class Snapshots:
    """Each seed's weights every `every` episodes, or with ``every_steps`` every that many env
    steps instead, and when it stops (for the greedy evaluation, `replication.envs.greedy`).
    ``taken``: one dict per snapshot (index, seed, episode: the seed's finished episodes then,
    steps, params). Step snapshots are taken after the learner learned from that step, at the
    same step for every active seed (active seeds share ``t``).
    """

    def __init__(self, seeds: list[int], every: int, episodes: int, every_steps: int = 0) -> None:
        if (every < 1) == (every_steps < 1):
            raise ValueError("set exactly one positive snapshot interval, got every="
                             f"{every}, every_steps={every_steps}")
        self.seeds, self.every, self.episodes = list(seeds), every, episodes
        self.every_steps = every_steps
        self.taken: list[dict] = []

    def on_step(self, obs: np.ndarray, active: np.ndarray) -> None:
        pass

    def on_episode_end(self, i: int, episode: int, learner: Learner) -> None:
        if self.every_steps < 1 and (episode % self.every == 0 or episode == self.episodes):
            self._take(i, episode, learner)

    def on_learned(self, learner: Learner, active: np.ndarray, done: np.ndarray) -> None:
        if self.every_steps > 0 and learner.t % self.every_steps == 0:
            for i in np.flatnonzero(active):
                self._take(int(i), int(done[i]), learner)

    def on_run_end(self, i: int, episodes: int, learner: Learner) -> None:
        """The network at the step budget; it replaces a snapshot taken at the same point (by
        episodes: the same last finished episode; by steps: the same step), since in the episode
        cadence learning went on after it, and in the step cadence it is the same network."""
        key, at = ("steps", int(learner.t)) if self.every_steps > 0 else ("episode", episodes)
        self.taken = [t for t in self.taken if not (t["index"] == i and t[key] == at)]
        self._take(i, episodes, learner)

    def _take(self, i: int, episode: int, learner: Learner) -> None:
        self.taken.append({"index": i, "seed": self.seeds[i], "episode": episode,
                           "steps": int(learner.t), "by_steps": self.every_steps > 0,
                           "params": learner.seed_params(i)})


@dataclass
class LockstepResult:
    """What a lockstep run produced (lists over the N positions of `seeds`)."""

    seeds: list[int]
    episodes: list[dict] = field(default_factory=list)
    """One row per finished episode: index (position in `seeds`), seed, episode, return, length,
    start, explored, start_epsilon, dqn_epsilon, steps (env steps so far)."""
    final_params: list[Any] = field(default_factory=list)
    """Each seed's weights when it finished."""


def run_lockstep(task: Any, learner: Learner, seeds: list[int], episodes: int, *,
                 max_steps: int | None = None, starts: StartSource | None = None,
                 hooks: tuple = (), progress: Callable[[int], None] | None = None
                 ) -> LockstepResult:
    """Train `learner` on `task` (one sub-env per seed) until each seed has `episodes` episodes
    or the learner has taken `max_steps` env steps (None: no step budget).

    A seed may appear more than once in `seeds` (e.g. under two start methods: the same initial
    weights and streams); rows carry ``index``, the position in `seeds`. `progress(n)` is called
    with the number of episodes just finished.
    """
    n = len(seeds)
    if task.n != n:
        raise ValueError(f"task has {task.n} sub-envs for {n} seeds")
    starts = starts or DefaultStarts()
    result = LockstepResult(seeds=list(seeds), final_params=[None] * n)
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"max_steps must be positive or None, got {max_steps}")
    loop = _LoopState(task, starts, n)
    while loop.active.any() and (max_steps is None or learner.t < max_steps):
        epsilon = learner.epsilon
        actions = learner.act(loop.obs, loop.active)
        next_obs, reward, terminated, truncated = task.step(actions, loop.active)
        learner.observe(loop.obs, actions, reward, next_obs, terminated)
        for hook in hooks:
            hook.on_step(loop.obs, loop.active)
        loop.accumulate(reward, next_obs)
        for i in np.flatnonzero(loop.active & (terminated | truncated)):
            record = loop.close_episode(int(i), seeds, epsilon, learner.t)
            result.episodes.append(record)
            for hook in hooks:
                hook.on_episode_end(int(i), record["episode"], learner)
            if record["episode"] == episodes:
                loop.active[i] = False
                result.final_params[i] = learner.seed_params(int(i))
            else:
                loop.begin_episode(int(i))
            if progress is not None:
                progress(1)
        learner.keep(loop.active)
        learner.learn(loop.active)
        for hook in hooks:
            hook.on_learned(learner, loop.active, loop.done)
    for i in np.flatnonzero(loop.active):  # stopped by the step budget
        result.final_params[i] = learner.seed_params(int(i))
        for hook in hooks:
            hook.on_run_end(int(i), int(loop.done[i]), learner)
    return result


class _LoopState:
    """Per-seed episode bookkeeping of `run_lockstep`: observations, returns, starts."""

    def __init__(self, task: Any, starts: StartSource, n: int) -> None:
        self.task, self.starts = task, starts
        self.active = np.ones(n, dtype=bool)
        self.done = np.zeros(n, dtype=np.int64)
        self.ep_return = np.zeros(n)
        self.ep_length = np.zeros(n, dtype=np.int64)
        self.obs = np.zeros((n, task.obs_dim), dtype=np.float32)
        self.current: list[tuple] = [None] * n  # type: ignore[list-item]
        for i in range(n):
            self.begin_episode(i)

    def begin_episode(self, i: int) -> None:
        proposal, meta = self.starts.propose(i)
        self.obs[i], applied = self.task.reset(i, proposal)
        self.current[i] = (proposal, applied, meta)

    def accumulate(self, reward: np.ndarray, next_obs: np.ndarray) -> None:
        self.ep_return += np.where(self.active, reward, 0.0)
        self.ep_length += self.active
        self.obs = next_obs.astype(np.float32, copy=True)

    def close_episode(self, i: int, seeds: list[int], epsilon: float, steps: int) -> dict:
        proposal, applied, meta = self.current[i]
        self.done[i] += 1
        record = {"index": i, "seed": seeds[i], "episode": int(self.done[i]),
                  "return": float(self.ep_return[i]), "length": int(self.ep_length[i]),
                  "start": applied, **meta, "dqn_epsilon": epsilon, "steps": steps}
        if proposal is not None:
            self.starts.report(i, proposal, float(self.ep_return[i]))
        self.ep_return[i], self.ep_length[i] = 0.0, 0
        return record
