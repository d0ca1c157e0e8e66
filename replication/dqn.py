"""DQN for N independent seeds trained in lockstep in one process (CleanRL style, one file).

Every seed has its own Q-network and target network, replay buffer, Adam state, exploration
schedule and random streams. The computation is batched across seeds: the networks' weights are
stacked along a leading seed axis and applied with ``torch.baddbmm``, the loss is the sum of the
seeds' own losses (so each seed's gradient is its own), Adam is elementwise, and gradient clipping
uses each seed's own norm. Random numbers come from numpy generators on each seed's named
streams, never from a shared generator, so seed ``s`` trained alone follows the same trajectory
as seed ``s`` trained among 50.

Runs are episode-count driven: every seed trains until it has finished ``episodes`` episodes; a
seed that is done stops acting and learning, and its final weights are frozen at that moment.
Because active seeds step together, they share the step counter ``t``: learning starts, training
frequency, target updates and the exploration schedule are the same function of ``t`` as for a
single seed.

Hyperparameters (`DQNConfig`) follow stable-baselines3's DQN semantics (train every
``train_freq`` env steps after ``learning_starts``, hard target updates, linear epsilon, Huber
loss, gradient-norm clipping), so `benchmarks/dqn.py` can train SB3 with the same values.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import torch
from torch.optim.adam import adam

from replication.seeding import rng

__all__ = ["DQNConfig", "TrainResult", "train", "q_values", "init_params"]


@dataclass(frozen=True)
class DQNConfig:
    """DQN hyperparameters. The paper gives none: these are a classic CartPole DQN (SB3's
    defaults where they learn CartPole, with a shorter exploration and a larger learning rate)."""

    hidden: tuple[int, ...] = (64, 64)
    """Hidden layer sizes of the Q-network MLP (ReLU), SB3's default ``net_arch``."""
    learning_rate: float = 1e-3
    """Adam learning rate."""
    adam_eps: float = 1e-8
    """Adam epsilon (torch's default, which SB3 uses)."""
    gamma: float = 0.99
    """Discount factor."""
    buffer_size: int = 50_000
    """Replay buffer capacity per seed (transitions)."""
    batch_size: int = 64
    """Transitions per gradient step."""
    learning_starts: int = 1_000
    """Env steps collected before the first gradient step."""
    train_freq: int = 4
    """Env steps between gradient phases."""
    gradient_steps: int = 1
    """Gradient steps per phase."""
    target_update_interval: int = 500
    """Env steps between hard target-network updates."""
    exploration_initial_eps: float = 1.0
    """Epsilon of the epsilon-greedy policy at step 0."""
    exploration_final_eps: float = 0.05
    """Epsilon after the linear decay."""
    exploration_steps: int = 10_000
    """Env steps over which epsilon decays linearly (SB3: exploration_fraction x total steps)."""
    max_grad_norm: float = 10.0
    """Gradient-norm clipping, per seed."""

    def __post_init__(self) -> None:
        checks = {
            "learning_rate": self.learning_rate > 0,
            "adam_eps": self.adam_eps > 0,
            "gamma": 0 <= self.gamma <= 1,
            "buffer_size": self.buffer_size >= self.batch_size,
            "batch_size": self.batch_size >= 1,
            "learning_starts": self.learning_starts >= 0,
            "train_freq": self.train_freq >= 1,
            "gradient_steps": self.gradient_steps >= 0,
            "target_update_interval": self.target_update_interval >= 1,
            "exploration_initial_eps": 0 <= self.exploration_initial_eps <= 1,
            "exploration_final_eps": 0 <= self.exploration_final_eps <= 1,
            "exploration_steps": self.exploration_steps >= 1,
            "max_grad_norm": self.max_grad_norm > 0,
            "hidden": len(self.hidden) >= 1 and all(int(h) >= 1 for h in self.hidden),
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"DQNConfig.{name}={getattr(self, name)!r} is out of range")

    def epsilon(self, t: int) -> float:
        """Exploration epsilon after `t` env steps."""
        fraction = min(1.0, t / self.exploration_steps)
        return self.exploration_initial_eps + fraction * (
            self.exploration_final_eps - self.exploration_initial_eps
        )


# ----------------------------------------------------------------------------- networks

Params = list[torch.Tensor]  # [W0 (N, in, h0), b0 (N, 1, h0), W1, b1, ...]


def init_params(seeds: list[int], sizes: list[int]) -> Params:
    """Stacked MLP weights, each seed initialized like ``torch.nn.Linear`` (uniform in
    +-1/sqrt(fan_in)) from its own stream."""
    layers: list[list[np.ndarray]] = [[] for _ in range(2 * (len(sizes) - 1))]
    for seed in seeds:
        g = rng(seed, "dqn/init")
        for j, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
            bound = 1 / np.sqrt(fan_in)
            layers[2 * j].append(g.uniform(-bound, bound, size=(fan_in, fan_out)))
            layers[2 * j + 1].append(g.uniform(-bound, bound, size=(1, fan_out)))
    return [torch.tensor(np.stack(p), dtype=torch.float32) for p in layers]


def forward(params: Params, x: torch.Tensor) -> torch.Tensor:
    """Q-values (N, B, actions) of inputs (N, B, obs_dim), seed by seed."""
    for j in range(0, len(params), 2):
        x = torch.baddbmm(params[j + 1], x, params[j])
        if j + 2 < len(params):
            x = torch.relu(x)
    return x


def q_values(params: Params, states: np.ndarray) -> np.ndarray:
    """Q-values (n, actions) of one seed's `params` (leading axis of size 1) on states (n, d)."""
    with torch.no_grad():
        x = torch.as_tensor(np.asarray(states, dtype=np.float32))[None]
        return forward(params, x)[0].numpy()


class _Uniforms:
    """Per-seed uniform numbers drawn in blocks: row i comes from seed i's own generator only."""

    def __init__(self, seeds: list[int], name: str, width: int, block: int = 512) -> None:
        self._gens = [rng(seed, name) for seed in seeds]
        self._width, self._block = width, block
        self._buffer = np.empty((len(seeds), block, width))
        self._next = block

    def draw(self) -> np.ndarray:
        if self._next == self._block:
            for i, g in enumerate(self._gens):
                self._buffer[i] = g.random((self._block, self._width))
            self._next = 0
        out = self._buffer[:, self._next]
        self._next += 1
        return out


# ----------------------------------------------------------------------------- training


@dataclass
class TrainResult:
    """What a lockstep run produced, per seed (lists in the order of `seeds`)."""

    seeds: list[int]
    episodes: list[dict] = field(default_factory=list)
    """One row per finished episode: seed, episode, return, length, start, explored,
    start_epsilon, dqn_epsilon, steps (the seed's env steps so far)."""
    batches: list[dict] = field(default_factory=list)
    """One entry per k episodes per seed: seed, episode (the batch's last), states (m, d),
    q_first_action (m,)."""
    final_params: list[Params] = field(default_factory=list)
    """Each seed's weights when it finished (leading axis 1)."""


def train(
    task: Any,
    seeds: list[int],
    episodes: int,
    config: DQNConfig = DQNConfig(),
    *,
    selectors: list[Any] | None = None,
    k: int = 100,
    max_points: int = 5000,
    progress: Callable[[int], None] | None = None,
) -> TrainResult:
    """Train one DQN per seed on `task` (one sub-env per seed) until each has `episodes` episodes.

    `selectors` (one per seed; None, or a None entry, for the env's own starts) choose every
    episode's start and receive its return. A seed may appear more than once (e.g. the same seed
    under two start methods, which then share their initial weights and streams); rows of the
    result carry ``slot``, the position in `seeds`. Every `k` episodes each seed keeps a seeded subsample of at most
    `max_points` of the states visited in those episodes, with Q(s, first action) under its
    network at that moment. `progress(n)` is called with the number of episodes just finished.
    """
    n, d, n_actions = len(seeds), task.obs_dim, task.n_actions
    if task.n != n:
        raise ValueError(f"task has {task.n} sub-envs for {n} seeds")
    if selectors is None:
        selectors = [None] * n
    if len(selectors) != n:
        raise ValueError(f"{len(selectors)} selectors for {n} seeds")
    c = config
    sizes = [d, *map(int, c.hidden), n_actions]
    # Learning state lives in "slots"; slot j trains seed slot_seed[j]. Finished seeds are
    # compacted away (below) so that the batched work shrinks as seeds finish.
    slot_seed = np.arange(n)
    params = [p.requires_grad_() for p in init_params(seeds, sizes)]
    target = [p.detach().clone() for p in params]
    adam_m = [torch.zeros_like(p) for p in params]
    adam_v = [torch.zeros_like(p) for p in params]
    adam_steps = [torch.tensor(0.0) for _ in params]

    # replay buffers, one row per slot: [obs, next_obs, action, reward, terminated]; active
    # seeds step together, so they fill the same position at every step
    cap = c.buffer_size
    buf = torch.zeros((n, cap, 2 * d + 3))
    act_uniforms = _Uniforms(seeds, "dqn/act", 2)
    replay_uniforms = _Uniforms(seeds, "dqn/replay", c.batch_size, block=64)

    result = TrainResult(seeds=list(seeds))
    result.final_params = [None] * n  # type: ignore[list-item]
    active = np.ones(n, dtype=bool)
    done_episodes = np.zeros(n, dtype=np.int64)
    ep_return = np.zeros(n)
    ep_length = np.zeros(n, dtype=np.int64)
    visited: list[list[np.ndarray]] = [[] for _ in range(n)]
    starts: list[tuple[Any, np.ndarray, dict]] = [None] * n  # type: ignore[list-item]
    obs = np.zeros((n, d), dtype=np.float32)

    def begin_episode(i: int) -> None:
        proposal = selectors[i].propose() if selectors[i] is not None else None
        meta = {"explored": None, "start_epsilon": np.nan}
        if selectors[i] is not None and getattr(selectors[i], "history", None):
            last = selectors[i].history[-1]
            meta = {"explored": bool(last.explored), "start_epsilon": float(last.epsilon)}
        obs[i], applied = task.reset(i, proposal)
        starts[i] = (proposal, applied, meta)

    def slot_params(j: int) -> Params:
        return [p[j:j + 1].detach().clone() for p in params]

    for i in range(n):
        begin_episode(i)

    t = 0
    while active.any():
        # act: epsilon-greedy on each seed's own network and stream
        epsilon = c.epsilon(t)
        with torch.no_grad():
            q_now = forward(params, torch.as_tensor(obs[slot_seed])[:, None, :])[:, 0]
        greedy = np.zeros(n, dtype=np.int64)
        greedy[slot_seed] = q_now.argmax(-1).numpy()
        u = act_uniforms.draw()
        actions = np.where(u[:, 0] < epsilon, (u[:, 1] * n_actions).astype(np.int64), greedy)
        actions[~active] = 0
        next_obs, reward, terminated, truncated = task.step(actions, active)

        # store real transitions; a time-limit truncation is not a terminal state
        row = np.concatenate([obs, next_obs, actions[:, None], reward[:, None],
                              terminated[:, None]], axis=1)
        buf[:, t % cap] = torch.as_tensor(row[slot_seed], dtype=torch.float32)

        for i in np.flatnonzero(active):
            visited[i].append(obs[i].copy())
        ep_return += np.where(active, reward, 0.0)
        ep_length += active
        obs = next_obs.astype(np.float32, copy=True)
        t += 1

        finished = np.flatnonzero(active & (terminated | truncated))
        slot_of = {int(i): j for j, i in enumerate(slot_seed)} if len(finished) else {}
        for i in finished:
            proposal, applied, meta = starts[i]
            done_episodes[i] += 1
            result.episodes.append({
                "slot": int(i), "seed": seeds[i], "episode": int(done_episodes[i]),
                "return": float(ep_return[i]), "length": int(ep_length[i]),
                "start": applied, **meta, "dqn_epsilon": epsilon, "steps": t,
            })
            if proposal is not None:
                selectors[i].report(proposal, float(ep_return[i]))
            ep_return[i], ep_length[i] = 0.0, 0
            if done_episodes[i] % k == 0 or done_episodes[i] == episodes:
                states = np.asarray(visited[i], dtype=np.float64)
                visited[i] = []
                if len(states) > max_points:
                    pick = rng(seeds[i], "dqn/states", int(done_episodes[i])).choice(
                        len(states), size=max_points, replace=False)
                    states = states[np.sort(pick)]
                result.batches.append({
                    "slot": int(i), "seed": seeds[i], "episode": int(done_episodes[i]),
                    "states": states,
                    "q_first_action": q_values(slot_params(slot_of[i]), states)[:, 0],
                })
            if done_episodes[i] == episodes:
                active[i] = False
                result.final_params[i] = slot_params(slot_of[i])
            else:
                begin_episode(i)
            if progress is not None:
                progress(1)

        # compact: drop the slots of finished seeds once a quarter of the slots are idle
        keep = np.flatnonzero(active[slot_seed])
        if 0 < len(keep) <= 0.75 * len(slot_seed):
            rows = torch.as_tensor(keep)
            params = [p.detach()[rows].clone().requires_grad_() for p in params]
            target = [p[rows].clone() for p in target]
            adam_m = [m[rows].clone() for m in adam_m]
            adam_v = [v[rows].clone() for v in adam_v]
            buf = buf[rows].clone()
            slot_seed = slot_seed[keep]

        # learn: every train_freq steps after learning_starts, each seed on its own batch
        if t > c.learning_starts and t % c.train_freq == 0 and active.any():
            size = min(t, cap)
            mask = torch.as_tensor(active[slot_seed], dtype=torch.float32)
            slot_rows = torch.arange(len(slot_seed))[:, None]
            for _ in range(c.gradient_steps):
                u = replay_uniforms.draw()[slot_seed]
                batch = buf[slot_rows, torch.as_tensor((u * size).astype(np.int64))]
                b_obs, b_next = batch[..., :d], batch[..., d:2 * d]
                b_act = batch[..., 2 * d].long()
                b_rew, b_term = batch[..., 2 * d + 1], batch[..., 2 * d + 2]
                with torch.no_grad():
                    q_next = forward(target, b_next).max(-1).values
                    y = b_rew + c.gamma * (1 - b_term) * q_next
                q = forward(params, b_obs).gather(-1, b_act[..., None])[..., 0]
                per_seed = torch.nn.functional.smooth_l1_loss(q, y, reduction="none").mean(-1)
                grads = torch.autograd.grad((per_seed * mask).sum(), params)
                # per-seed gradient-norm clipping (SB3: clip_grad_norm_ of each model)
                norms = torch.sqrt(sum(g.pow(2).flatten(1).sum(1) for g in grads))
                scale = torch.clamp(c.max_grad_norm / (norms + 1e-6), max=1.0)
                grads = [g * scale.view(-1, *([1] * (g.dim() - 1))) for g in grads]
                with torch.no_grad():
                    adam(params, grads, adam_m, adam_v, [], adam_steps, fused=True,
                         amsgrad=False, beta1=0.9, beta2=0.999, lr=c.learning_rate,
                         weight_decay=0.0, eps=c.adam_eps, maximize=False)
        if t % c.target_update_interval == 0:
            with torch.no_grad():
                for tp, p in zip(target, params):
                    tp.copy_(p)
    return result
