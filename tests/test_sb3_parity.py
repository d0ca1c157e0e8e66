"""Our DQN update is stable-baselines3's: the same initial weights, transitions and minibatch
indices give the same parameters after every update.

SB3 trains through its own `learn` loop on a scripted env (its rollouts, its learning-starts,
`train_freq`, `gradient_steps` and target-update timing, its Huber loss, gradient clipping and
Adam); its replay sampling is replaced by recorded indices. Our `StackedDQN` then observes SB3's
stored transitions in order, draws the same indices, and must end with SB3's online and target
weights. Tolerance: 1e-5 absolute, from Adam (SB3's ``torch.optim.Adam`` rounds in another order
than our elementwise kernels, `StackedDQN._adam`).

Where ours differs from SB3 on purpose, a test says so:
- the order of a gradient phase and a target update due at the same step (SB3: target first;
  ours by default: gradients first, `DQNConfig.sb3_target_order`);
- Double DQN targets, which SB3's DQN does not have: checked against their definition.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from replication.dqn import DQNConfig, StackedDQN

T = 700


class Scripted(gym.Env):
    """Observations, rewards and terminations from a fixed stream, whatever the action."""

    observation_space = spaces.Box(-5, 5, (4,), np.float32)
    action_space = spaces.Discrete(2)

    def __init__(self):
        self._g = np.random.default_rng(7)

    def _obs(self):
        return self._g.normal(0, 1, 4).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._obs(), {}

    def step(self, action):
        reward = float(self._g.normal(1.0, 0.5)) + 0.1 * int(action)
        return self._obs(), reward, bool(self._g.random() < 0.05), False, {}


def _sb3_run(config: DQNConfig, steps: int):
    sb3 = pytest.importorskip("stable_baselines3")
    model = sb3.DQN("MlpPolicy", Scripted(), learning_rate=config.learning_rate,
                    buffer_size=config.buffer_size, learning_starts=config.learning_starts,
                    batch_size=config.batch_size, tau=config.tau, gamma=config.gamma,
                    train_freq=config.train_freq, gradient_steps=config.gradient_steps,
                    target_update_interval=config.target_update_interval,
                    exploration_fraction=config.exploration_steps / steps,
                    exploration_initial_eps=config.exploration_initial_eps,
                    exploration_final_eps=config.exploration_final_eps,
                    max_grad_norm=config.max_grad_norm, seed=0, device="cpu",
                    policy_kwargs={"net_arch": list(config.hidden)})
    initial = [p.detach().clone() for p in model.q_net.parameters()]
    buffer, drawn, g = model.replay_buffer, [], np.random.default_rng(11)

    def sample(batch_size, env=None):
        upper = buffer.buffer_size if buffer.full else buffer.pos
        index = g.integers(0, upper, batch_size)
        drawn.append((index, upper))
        return buffer._get_samples(index, env)

    buffer.sample = sample
    model.learn(steps)
    return model, initial, drawn


def _flat(parameters) -> torch.Tensor:
    """SB3's Linear layers (weight (out, in), bias (out,)) in our flat layout (W (in, out), b)."""
    parts = list(parameters)
    return torch.cat([(p.detach().T if p.ndim == 2 else p.detach()[None]).reshape(-1)
                      for p in parts])[None]


def _ours(config: DQNConfig, model, initial, drawn):
    buffer = model.replay_buffer
    agent = StackedDQN([0], 4, 2, config)
    agent.flat = _flat(initial).clone()
    agent.target_flat = agent.flat.clone()
    indices = iter(drawn)

    def draw():
        index, upper = next(indices)
        return ((index + 0.5) / upper)[None]

    agent._replay_uniforms.draw = draw
    active = np.ones(1, dtype=bool)
    for t in range(buffer.pos):
        agent.observe(buffer.observations[t], buffer.actions[t, 0].astype(np.int64),
                      buffer.rewards[t], buffer.next_observations[t], buffer.dones[t])
        agent.learn(active)
    assert next(indices, None) is None, "ours made fewer gradient steps than SB3"
    return agent


CONFIGS = {
    "hard target, clipped": DQNConfig(hidden=(16, 16), learning_starts=100, train_freq=4,
                                      gradient_steps=2, target_update_interval=100,
                                      batch_size=16, buffer_size=5000, max_grad_norm=0.5,
                                      exploration_steps=300, sb3_target_order=True),
    "polyak, every step": DQNConfig(hidden=(8,), learning_starts=50, train_freq=1,
                                    gradient_steps=1, target_update_interval=3, tau=0.3,
                                    batch_size=8, buffer_size=5000, gamma=0.9,
                                    exploration_steps=200, sb3_target_order=True),
}


@pytest.mark.parametrize("name", CONFIGS)
def test_our_updates_are_stable_baselines3s(name):
    config = CONFIGS[name]
    model, initial, drawn = _sb3_run(config, T)
    assert drawn, "SB3 made no gradient step"
    expected = T - config.learning_starts if config.train_freq == 1 else None
    if expected is not None:
        assert len(drawn) == expected * config.gradient_steps
    agent = _ours(config, model, initial, drawn)
    torch.testing.assert_close(agent.flat, _flat(model.q_net.parameters()), rtol=0, atol=1e-5)
    torch.testing.assert_close(agent.target_flat, _flat(model.q_net_target.parameters()),
                               rtol=0, atol=1e-5)
    for t in (0, 50, 150, 299, 300, 600):
        assert model.exploration_schedule(1 - t / T) == pytest.approx(config.epsilon(t), abs=1e-12)


def test_our_default_order_updates_the_target_after_the_gradient_phase_unlike_sb3():
    config = CONFIGS["hard target, clipped"]
    model, initial, drawn = _sb3_run(config, T)
    ours = _ours(replace_order(config), model, initial, drawn)
    # every target update of this config falls on a training step: our target holds that
    # step's gradient phase too, and the runs part from the first one on (step 200)
    difference = (ours.target_flat - _flat(model.q_net_target.parameters())).abs().max()
    assert difference > 1e-3


def replace_order(config: DQNConfig) -> DQNConfig:
    from dataclasses import replace

    return replace(config, sb3_target_order=False)


def test_double_dqn_targets_follow_their_definition():
    config = DQNConfig(hidden=(8,), double_q=True, gamma=0.9)
    agent = StackedDQN([0, 1], 3, 4, config)
    agent.target_flat = agent.flat + 0.1 * torch.randn_like(agent.flat)
    g = torch.Generator().manual_seed(0)
    b_next = torch.randn(2, 5, 3, generator=g)
    b_rew, b_term = torch.randn(2, 5, generator=g), (torch.rand(2, 5, generator=g) < 0.3).float()
    y = agent.targets(b_next, b_rew, b_term)
    from replication.dqn import forward

    pick = forward(agent.params, b_next).argmax(-1, keepdim=True)  # the online net chooses
    value = forward(agent.target, b_next).gather(-1, pick)[..., 0]  # the target values it
    torch.testing.assert_close(y, b_rew + 0.9 * (1 - b_term) * value, rtol=0, atol=0)
