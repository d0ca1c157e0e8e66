"""DQN for N independent seeds stacked in one learner (`StackedDQN`, CleanRL style).

Every seed has its own Q-network and target network, replay buffer, Adam state, exploration
schedule and random streams. The computation is batched across seeds: the networks' weights are
stacked along a leading seed axis and applied with `replication.matmul.baddbmm` (each product
rounded as its definition, on any CPU and for any number of rows), the loss is the sum of the
seeds' own losses (so each seed's gradient is its own), Adam is elementwise, and gradient clipping
uses each seed's own norm. Random numbers come from numpy generators on each seed's named
streams, never from a shared generator.

**Batch invariance.** Every operation computes a seed's rows exactly as it would for that seed
alone (one torch thread; see `StackedDQN._adam` for the one place that needed care), so a seed's
trajectory is bitwise the same whatever other seeds share its batch and whenever they finish.

The learner knows nothing of start states, coverage or environments: `replication.experiment.lockstep`
drives it. Active seeds step together, so they share the step counter ``t``: learning starts,
training frequency, target updates and the exploration schedule are the same function of ``t``
as for a single seed.

Hyperparameters (`DQNConfig`) follow stable-baselines3's DQN semantics (train every
``train_freq`` env steps after ``learning_starts``, hard target updates, linear epsilon, Huber
loss, gradient-norm clipping), so `benchmarks/dqn.py` can train SB3 with the same values.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import math

import numpy as np
import torch

from replication.fast.kernels import epsilon_greedy, replay_rows, store_transitions
from replication.fast.torch import forward_flat, fused_step
from replication.matmul import baddbmm, bmm, flat_layout, mlp_rows, sqrt
from replication.seeding import rng

__all__ = ["DQNConfig", "StackedDQN", "Params", "forward", "q_values", "init_params"]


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
    double_q: bool = False
    """Double DQN targets (van Hasselt, Guez & Silver 2016): the online network picks the next
    action, the target network values it. Off: the classic max over the target network."""
    tau: float = 1.0
    """Polyak coefficient of each target update, ``target <- tau * online + (1 - tau) * target``
    every `target_update_interval` steps (SB3's ``tau``); 1 is the hard copy of classic DQN."""
    learning_rate_final: float | None = None
    """A linear learning-rate schedule: from `learning_rate` at step 0 to this floor at
    `learning_rate_steps` env steps, constant after. None: a constant learning rate."""
    learning_rate_steps: int = 100_000
    """Env steps over which the learning rate decays to `learning_rate_final`."""
    sb3_target_order: bool = field(default=False, metadata={"identity": "omit at default"})
    """At a step that is due both a gradient phase and a target update, update the target
    first, as stable-baselines3 does (its ``_on_step`` runs during the rollout, ``train`` after
    it; `tests/test_sb3_parity.py`). False: the gradient phase first, so the target holds that
    phase's updates too; every committed result was trained so."""

    def __post_init__(self) -> None:
        checks = {  # field -> (whether its value is allowed, the allowed range in words)
            "learning_rate": (self.learning_rate > 0, "> 0"),
            "adam_eps": (self.adam_eps > 0, "> 0"),
            "gamma": (0 <= self.gamma <= 1, "in [0, 1]"),
            "buffer_size": (self.buffer_size >= self.batch_size,
                            f">= batch_size ({self.batch_size})"),
            "batch_size": (self.batch_size >= 1, ">= 1"),
            "learning_starts": (self.learning_starts >= 0, ">= 0"),
            "train_freq": (self.train_freq >= 1, ">= 1"),
            "gradient_steps": (self.gradient_steps >= 0, ">= 0"),
            "target_update_interval": (self.target_update_interval >= 1, ">= 1"),
            "exploration_initial_eps": (0 <= self.exploration_initial_eps <= 1, "in [0, 1]"),
            "exploration_final_eps": (0 <= self.exploration_final_eps <= 1, "in [0, 1]"),
            "exploration_steps": (self.exploration_steps >= 1, ">= 1"),
            "max_grad_norm": (self.max_grad_norm > 0, "> 0"),
            "hidden": (len(self.hidden) >= 1 and all(int(h) >= 1 for h in self.hidden),
                       "one or more layer widths, each >= 1"),
            "tau": (0 < self.tau <= 1, "in (0, 1]"),
            "learning_rate_final": (self.learning_rate_final is None
                                    or self.learning_rate_final > 0, "None or > 0"),
            "learning_rate_steps": (self.learning_rate_steps >= 1, ">= 1"),
        }
        for name, (ok, allowed) in checks.items():
            if not ok:
                raise ValueError(f"DQNConfig.{name}={getattr(self, name)!r} is out of range: "
                                 f"it must be {allowed}")

    def lr(self, t: int) -> float:
        """The learning rate after `t` env steps."""
        if self.learning_rate_final is None:
            return self.learning_rate
        fraction = min(1.0, t / self.learning_rate_steps)
        return self.learning_rate + fraction * (self.learning_rate_final - self.learning_rate)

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
        x = baddbmm(params[j + 1], x, params[j])
        if j + 2 < len(params):
            x = torch.relu_(x)
    return x


class _Linear(torch.autograd.Function):
    """``x @ W + b`` by `replication.matmul.baddbmm`, with the gradients of ``derivatives.yaml``
    in its products: what autograd differentiates in `forward_autograd`."""

    @staticmethod
    def forward(ctx, x, weight, bias):
        ctx.save_for_backward(x, weight)
        return baddbmm(bias, x, weight)

    @staticmethod
    def backward(ctx, grad):
        x, weight = ctx.saved_tensors
        return (bmm(grad, weight.transpose(1, 2)), bmm(x.transpose(1, 2), grad),
                grad.sum(1, keepdim=True))


def forward_autograd(params: Params, x: torch.Tensor) -> torch.Tensor:
    """`forward` through autograd (`_Linear` and ``torch.relu``), for `StackedDQN`'s reference
    gradient."""
    for j in range(0, len(params), 2):
        x = _Linear.apply(x, params[j], params[j + 1])
        if j + 2 < len(params):
            x = torch.relu(x)
    return x


def q_values(params: Params, states: np.ndarray) -> np.ndarray:
    """Q-values (n, actions) of one seed's `params` (leading axis of size 1) on states (n, d);
    a state's values do not depend on the other states given with it."""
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


# ----------------------------------------------------------------------------- the learner


class StackedDQN:
    """N independent DQNs (one per seed) whose weights are stacked along a leading axis.

    Rows ("slots") start as the seeds in the order given; `keep` drops the rows of finished seeds
    so the batched work shrinks. Every method takes and returns arrays over all N seeds (index
    ``i`` = position in `seeds`), whatever rows remain, so callers never see slots.

    All weights of a row live in one flat row of ``flat`` (rows, P), layer after layer as
    `replication.matmul.flat_layout` places them; `params` are views of it (shapes as
    `init_params`), so the gradient, its clipping and Adam are a handful of kernels
    over one (rows, P) tensor instead of a few per layer tensor (`benchmarks/dqn.py`).
    """

    ADAM_BETAS = (0.9, 0.999)
    """torch's Adam defaults (SB3's DQN keeps them)."""

    def __init__(self, seeds: list[int], obs_dim: int, n_actions: int, config: DQNConfig) -> None:
        self.config, self.n, self.obs_dim, self.n_actions = config, len(seeds), obs_dim, n_actions
        self.t = 0
        """Env steps taken (shared by all active seeds)."""
        self._slot_seed = np.arange(self.n)  # row j holds seed index _slot_seed[j]
        sizes = [obs_dim, *map(int, config.hidden), n_actions]
        self._layout = flat_layout(sizes)
        self.flat = torch.cat([p.flatten(1) for p in init_params(seeds, sizes)], 1)
        self.target_flat = self.flat.clone()
        self.adam_m = torch.zeros_like(self.target_flat)
        self.adam_v = torch.zeros_like(self.target_flat)
        self.adam_step = 0
        """Adam updates so far (shared: active seeds update together)."""
        # replay rows: [obs, next_obs, action, reward, terminated]; active seeds step together,
        # so they fill the same position at every step. Row i is seed i's for the whole run
        # (`keep` drops slots, never buffer rows: copying the buffer is what made dropping
        # costly, 165 MB at 75 CartPole seeds)
        self.buffer = torch.zeros((self.n, config.buffer_size, 2 * obs_dim + 3))
        self._act_uniforms = _Uniforms(seeds, "dqn/act", 2)
        self._replay_uniforms = _Uniforms(seeds, "dqn/replay", config.batch_size, block=64)

    def _views(self, flat: torch.Tensor) -> Params:
        """The layer tensors of `flat` (rows, P) as views, shapes as `init_params`."""
        out, rows = [], flat.shape[0]
        for start, fan_in, fan_out in self._layout.tolist():
            end = start + fan_in * fan_out
            out += [flat[:, start:end].view(rows, fan_in, fan_out),
                    flat[:, end:end + fan_out].view(rows, 1, fan_out)]
        return out

    @property
    def flat(self) -> torch.Tensor:
        """Every row's online weights, (rows, P)."""
        return self._flat

    @flat.setter
    def flat(self, flat: torch.Tensor) -> None:
        self._flat, self._params = flat, self._views(flat)

    @property
    def params(self) -> Params:
        """The online weights, per layer (views of `flat`, made once per `flat`: the acting
        step reads them at every env step)."""
        return self._params

    @property
    def target(self) -> Params:
        """The target weights, per layer (views of `target_flat`)."""
        return self._views(self.target_flat)

    @target.setter
    def target(self, layers: Params) -> None:
        self.target_flat = torch.cat([p.detach().flatten(1) for p in layers], 1)

    @property
    def epsilon(self) -> float:
        """The exploration epsilon at the current step."""
        return self.config.epsilon(self.t)

    def act(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Epsilon-greedy actions (N,) on each seed's own network and stream (0 where inactive)."""
        q_now = mlp_rows(self.flat.numpy(), self._layout, obs[self._slot_seed])
        actions = np.empty(self.n, dtype=np.int64)
        epsilon_greedy(q_now, self._slot_seed, self._act_uniforms.draw(), self.epsilon,
                       self.n_actions, np.asarray(active, dtype=bool), actions)
        return actions

    def observe(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
                next_obs: np.ndarray, terminated: np.ndarray) -> None:
        """Store one transition per seed (a time-limit truncation is not terminal) and count the
        step."""
        store_transitions(self.buffer.numpy(), self.t % self.config.buffer_size,
                          *(np.asarray(a) for a in (obs, next_obs, actions, rewards, terminated)))
        self.t += 1

    def keep(self, active: np.ndarray) -> None:
        """Drop the rows (slots) of seeds that have become inactive, so that every batched kernel
        computes only active seeds. Dropping copies the weights, target and Adam moments but
        never the replay buffer (row i stays seed i's; the replay index maps slots to rows), so
        it is cheap enough to do as soon as one seed stops."""
        keep = np.flatnonzero(active[self._slot_seed])
        if not 0 < len(keep) < len(self._slot_seed):
            return
        rows = torch.as_tensor(keep)
        self.flat = self.flat[rows].clone()
        self.target_flat = self.target_flat[rows].clone()
        self.adam_m = self.adam_m[rows].clone()
        self.adam_v = self.adam_v[rows].clone()
        self._slot_seed = self._slot_seed[keep]

    def seed_params(self, i: int) -> Params:
        """A copy of seed `i`'s current weights (leading axis 1)."""
        j = int(np.flatnonzero(self._slot_seed == i)[0])
        return [p[j:j + 1].clone() for p in self.params]

    def learn(self, active: np.ndarray) -> None:
        """After every `train_freq` steps past `learning_starts`, `gradient_steps` updates of
        every active seed on its own replay batch; then a target update when due (before them
        with `DQNConfig.sb3_target_order`)."""
        c = self.config
        due = self.t % c.target_update_interval == 0
        if due and c.sb3_target_order:
            self._update_target()
        if self.t > c.learning_starts and self.t % c.train_freq == 0 and active.any():
            mask = torch.as_tensor(active[self._slot_seed], dtype=torch.float32)
            for _ in range(c.gradient_steps):
                self.update(self._replay_batch(), mask)
        if due and not c.sb3_target_order:
            self._update_target()

    def _update_target(self) -> None:
        """A hard copy of the online weights, or Polyak averaging with ``tau < 1``."""
        c = self.config
        with torch.no_grad():
            if c.tau == 1.0:
                self.target_flat.copy_(self.flat)
            else:  # one IEEE operation per kernel, as in `_adam`
                self.target_flat.mul_(1 - c.tau).add_(self.flat * c.tau)

    def _replay_batch(self) -> tuple[torch.Tensor, ...]:
        """Every slot's batch (obs, next_obs, action, reward, terminated), each (slots, batch,
        ...): its seed's transitions ``int(u * size)`` of its own buffer row, ``u`` its own
        replay uniforms (`replication.fast.kernels.replay_rows`)."""
        size = min(self.t, self.config.buffer_size)
        u = self._replay_uniforms.draw()[self._slot_seed]
        batch = replay_rows(self.buffer.numpy(), self._slot_seed, u, size, self.obs_dim)
        return tuple(torch.from_numpy(b) for b in batch)

    def targets(self, b_next: torch.Tensor, b_rew: torch.Tensor,
                b_term: torch.Tensor) -> torch.Tensor:
        """TD targets ``r + gamma (1 - terminated) Q_target(s', a')`` with a' the target's argmax
        (classic) or the online network's (`DQNConfig.double_q`)."""
        c = self.config
        with torch.no_grad():
            q_target = torch.from_numpy(forward_flat(self.target_flat, self._layout, b_next)[-1])
            if c.double_q:
                online = torch.from_numpy(forward_flat(self.flat, self._layout, b_next)[-1])
                best = online.argmax(-1, keepdim=True)
                q_next = q_target.gather(-1, best)[..., 0]
            else:
                q_next = q_target.max(-1).values
            return b_rew + c.gamma * (1 - b_term) * q_next

    def update(self, batch: tuple[torch.Tensor, ...], mask: torch.Tensor) -> None:
        """One gradient step of every row on its own batch (obs, next_obs, action, reward,
        terminated; each with a leading row axis); rows where `mask` is 0 learn nothing.

        The loss of row i is ``mask_i * mean_b smooth_l1(q_ib, y_ib)``. Where torch's rewrites
        are on, the step is one numba call (`replication.fast.torch.fused_step`); else torch's
        own: autograd's gradient and Adam's kernels, the code that call replicates bit for bit."""
        c = self.config
        if fused_step(self, batch, mask):
            return
        b_obs, b_next, b_act, b_rew, b_term = batch
        y = self.targets(b_next, b_rew, b_term)
        grad = self._gradient(b_obs, b_act[..., None], y, mask)
        with torch.no_grad():
            # per-seed gradient-norm clipping (SB3: clip_grad_norm_ of each model), one row each
            norms = sqrt(grad.pow(2).sum(1, keepdim=True))
            scale = torch.clamp(c.max_grad_norm / (norms + 1e-6), max=1.0)
        self._adam(grad, scale)

    def _gradient(self, b_obs: torch.Tensor, index: torch.Tensor, y: torch.Tensor,
                  mask: torch.Tensor) -> torch.Tensor:
        """The loss's gradient (rows, P) by torch's autograd, through the portable products
        (`forward_autograd`)."""
        layers = self._views(self.flat.detach().clone().requires_grad_())
        q = forward_autograd(layers, b_obs).gather(-1, index)[..., 0]
        per_seed = torch.nn.functional.smooth_l1_loss(q, y, reduction="none").mean(-1)
        grads = torch.autograd.grad((per_seed * mask).sum(), layers)
        return torch.cat([g.flatten(1) for g in grads], 1)

    def adam_scalars(self) -> tuple[float, float]:
        """The next Adam step's ``(step size, root correction)``, counting the step: torch's
        ``lr / (1 - b1^t)`` and ``sqrt(1 - b2^t)`` with betas 0.9 / 0.999."""
        b1, b2 = self.ADAM_BETAS
        self.adam_step += 1
        step_size = self.config.lr(self.t) / (1 - b1 ** self.adam_step)
        return step_size, math.sqrt(1 - b2 ** self.adam_step)

    def _adam(self, grad: torch.Tensor, scale: torch.Tensor | None = None) -> None:
        """One Adam update of `flat` by ``grad * scale`` (rows, P; `scale` (rows, 1) the clipping
        factors, None: 1): torch's algorithm, betas 0.9 / 0.999, no weight decay, one torch
        kernel per IEEE operation (the square root correctly rounded, `replication.matmul.sqrt`),
        so every seed's rows round as they would alone.

        Why not ``torch.optim``'s fused or foreach Adam: their kernels contract several operations
        (fused multiply-adds) in the vectorized loop but not in the scalar loop that handles a
        tensor's last few elements, so a seed's result depended on where its rows fell in the
        stacked tensor. Plain multiply, add, sqrt and divide are correctly rounded in both loops
        (and `replication.fast.kernels.adam` does the same operations in one pass)."""
        b1, b2 = self.ADAM_BETAS
        step_size, root_correction = self.adam_scalars()
        g = grad if scale is None else grad * scale
        self.adam_m.mul_(b1).add_(g * (1 - b1))
        self.adam_v.mul_(b2).add_((g * g).mul_(1 - b2))
        denom = sqrt(self.adam_v).div_(root_correction).add_(self.config.adam_eps)
        self.flat.sub_((self.adam_m / denom).mul_(step_size))
