"""Tests of the lockstep multi-seed DQN and the vectorized tasks."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from replication.dqn import DQNConfig, q_values
from replication.experiment.training import train_learner
from replication.envs.registry import make_task
from replication.envs.tasks import CartPoleTask

FAST = DQNConfig(learning_starts=100, exploration_steps=1_000, buffer_size=5_000,
                 target_update_interval=100)


class Trained:
    """A lockstep DQN run as the tests read it."""

    def __init__(self, task, seeds, episodes, config, k, states_per_batch=5000):
        self.result, self.batches, _ = train_learner(task, seeds, episodes, config, k=k,
                                              states_per_batch=states_per_batch)
        self.episodes, self.final_params = self.result.episodes, self.result.final_params


def train(task, seeds, episodes, config, k, max_points=5000):
    return Trained(task, seeds, episodes, config, k, max_points)


def returns(result, seed):
    return [e["return"] for e in result.episodes if e["seed"] == seed]


def test_seed_trained_alone_matches_seed_among_others():
    alone = train(CartPoleTask([3]), [3], 40, FAST, k=20)
    among = train(CartPoleTask(list(range(50))), list(range(50)), 40, FAST, k=20)
    assert returns(alone, 3) == returns(among, 3)
    for a, b in zip(alone.final_params[0], among.final_params[3]):
        assert torch.allclose(a, b, atol=1e-5)


def test_same_seeds_same_run():
    a = train(CartPoleTask([0, 1]), [0, 1], 25, FAST, k=10)
    b = train(CartPoleTask([0, 1]), [0, 1], 25, FAST, k=10)
    assert len(a.episodes) == len(b.episodes)
    for x, y in zip(a.episodes, b.episodes):
        assert x["return"] == y["return"] and np.array_equal(x["start"], y["start"])
    for p, q in zip(a.final_params[0], b.final_params[0]):
        assert torch.equal(p, q)
    assert returns(a, 0) != returns(a, 1)


def test_runs_are_episode_count_driven():
    result = train(CartPoleTask([0, 1, 2]), [0, 1, 2], 30, FAST, k=10, max_points=50)
    for seed in (0, 1, 2):
        eps = [e["episode"] for e in result.episodes if e["seed"] == seed]
        assert eps == list(range(1, 31))
        batches = [b for b in result.batches if b["seed"] == seed]
        assert [b["episode"] for b in batches] == [10, 20, 30]
        assert all(len(b["states"]) <= 50 for b in batches)
    # the last batch's Q-values come from the network as it finished
    last = [b for b in result.batches if b["seed"] == 1][-1]
    q = q_values(result.final_params[1], last["states"])[:, 0]
    assert np.allclose(q, last["q_first_action"], atol=1e-6)


def test_batches_hold_the_visited_states():
    result = train(CartPoleTask([0]), [0], 10, FAST, k=10, max_points=10_000)
    lengths = sum(e["length"] for e in result.episodes)
    states = result.batches[0]["states"]
    assert len(states) == lengths
    starts = np.array([e["start"] for e in result.episodes])
    first_rows = np.cumsum([0] + [e["length"] for e in result.episodes[:-1]])
    assert np.allclose(states[first_rows][:, [0, 2]], starts, atol=1e-6)


def test_learning_improves_cartpole_returns():
    result = train(CartPoleTask([0, 1]), [0, 1], 300, DQNConfig(), k=100)
    for seed in (0, 1):
        r = returns(result, seed)
        assert np.mean(r[-50:]) > 2 * np.mean(r[:50]), seed


def test_cartpole_task_steps_like_gymnasium_cartpole():
    task = CartPoleTask([5, 6])
    obs, start = task.reset(0, np.array([1.0, -0.1]))
    assert obs[0] == pytest.approx(1.0) and obs[2] == pytest.approx(-0.1)
    reference = gym.make("CartPole-v1").unwrapped
    reference.reset(seed=0)
    reference.state = np.array(task.env.state[:, 0])
    actions = np.random.default_rng(0).integers(2, size=200)
    for a in actions:
        ref_obs, ref_r, ref_term, _, _ = reference.step(int(a))
        nxt, r, term, trunc = task.step(np.array([a, 0]), np.array([True, True]))
        assert np.allclose(nxt[0], ref_obs) and r[0] == ref_r == 1.0
        assert term[0] == ref_term
        if ref_term:
            break
    assert ref_term, "a random policy should topple the pole within 200 steps"


def test_cartpole_reset_draws_from_the_seed_stream_only():
    a, b = CartPoleTask([7]), CartPoleTask([1, 2, 7])
    assert np.array_equal(a.reset(0, None)[0], b.reset(2, None)[0])


def test_dqn_config_is_validated():
    with pytest.raises(ValueError, match="gamma"):
        DQNConfig(gamma=1.5)
    with pytest.raises(ValueError, match="buffer_size"):
        DQNConfig(buffer_size=10, batch_size=64)
    c = DQNConfig(exploration_steps=100, exploration_final_eps=0.1)
    assert c.epsilon(0) == 1.0 and c.epsilon(50) == pytest.approx(0.55) and c.epsilon(10**6) == pytest.approx(0.1)


def test_make_task_refuses_unknown_env():
    with pytest.raises(ValueError, match="unknown env"):
        make_task("pong", [0])


def test_batch_invariant_adam_matches_torch_adam():
    from replication.dqn import StackedDQN

    config = DQNConfig(learning_rate=3e-3)
    learner = StackedDQN([0, 1], 4, 2, config)
    reference = [p.detach().clone().requires_grad_() for p in learner.params]
    optimizer = torch.optim.Adam(reference, lr=config.learning_rate, eps=config.adam_eps)
    g = torch.Generator().manual_seed(0)
    for _ in range(5):
        grads = [torch.randn(p.shape, generator=g) for p in learner.params]
        learner._adam(torch.cat([grad.flatten(1) for grad in grads], 1))
        for p, grad in zip(reference, grads):
            p.grad = grad.clone()
        optimizer.step()
    for ours, theirs in zip(learner.params, reference):
        assert torch.allclose(ours, theirs, rtol=1e-5, atol=1e-7)


def _reference_update(learner, batch, config):
    """One update of seed row 0 by torch.nn + torch.optim.Adam + clip_grad_norm_."""
    sizes = [learner.obs_dim, *config.hidden, learner.n_actions]
    def net(params):
        layers = []
        for j in range(0, len(params), 2):
            linear = torch.nn.Linear(sizes[j // 2], sizes[j // 2 + 1])
            with torch.no_grad():
                linear.weight.copy_(params[j][0].T)
                linear.bias.copy_(params[j + 1][0, 0])
            layers += [linear, torch.nn.ReLU()]
        return torch.nn.Sequential(*layers[:-1])
    online, target = net(learner.params), net(learner.target)
    optimizer = torch.optim.Adam(online.parameters(), lr=config.lr(learner.t), eps=config.adam_eps)
    obs, nxt, act, rew, term = (b[0] for b in batch)
    with torch.no_grad():
        if config.double_q:
            best = online(nxt).argmax(-1, keepdim=True)
            q_next = target(nxt).gather(-1, best)[:, 0]
        else:
            q_next = target(nxt).max(-1).values
        y = rew + config.gamma * (1 - term) * q_next
    q = online(obs).gather(-1, act[:, None])[:, 0]
    loss = torch.nn.functional.smooth_l1_loss(q, y)
    optimizer.zero_grad()
    loss.backward()
    torch.nn.utils.clip_grad_norm_(online.parameters(), config.max_grad_norm)
    optimizer.step()
    return [t for layer in online if isinstance(layer, torch.nn.Linear)
            for t in (layer.weight.detach().T, layer.bias.detach())]


@pytest.mark.parametrize("variant", [{}, {"double_q": True},
                                     {"learning_rate_final": 1e-4, "learning_rate_steps": 10},
                                     {"max_grad_norm": 0.01}])
def test_one_update_matches_a_plain_torch_reference(variant):
    from replication.dqn import StackedDQN

    config = DQNConfig(hidden=(16, 16), **variant)
    learner = StackedDQN([0], 4, 2, config)
    learner.t = 5
    with torch.no_grad():  # a target network that differs from the online one
        learner.target = [p + 0.05 * torch.randn(p.shape, generator=torch.Generator().manual_seed(j))
                          for j, p in enumerate(learner.params)]
    g = torch.Generator().manual_seed(1)
    batch = (torch.randn(1, 64, 4, generator=g), torch.randn(1, 64, 4, generator=g),
             torch.randint(0, 2, (1, 64), generator=g), torch.randn(1, 64, generator=g),
             (torch.rand(1, 64, generator=g) < 0.3).float())
    expected = _reference_update(learner, batch, config)
    learner.update(batch, torch.ones(1))
    for ours, theirs in zip(learner.params, expected):
        assert torch.allclose(ours[0].reshape(theirs.shape), theirs, rtol=1e-5, atol=1e-6)


def test_polyak_target_update_moves_the_target_by_tau():
    from replication.dqn import StackedDQN

    learner = StackedDQN([0], 4, 2, DQNConfig(hidden=(8,), tau=0.25, target_update_interval=1))
    old = [t.clone() for t in learner.target]
    with torch.no_grad():
        for p in learner.params:
            p.add_(1.0)
    learner.t = 1
    learner.learn(np.zeros(1, dtype=bool))
    for new, before, p in zip(learner.target, old, learner.params):
        assert torch.allclose(new, 0.75 * before + 0.25 * p.detach(), atol=1e-7)


def test_truncated_transitions_bootstrap_and_terminated_ones_do_not():
    from replication.dqn import StackedDQN
    from replication.experiment.lockstep import run_lockstep

    class Corridor:
        """Sub-env 0 always truncates after 3 steps, sub-env 1 terminates after 3 steps."""
        n, obs_dim, n_actions = 2, 4, 2

        def __init__(self):
            self.t = np.zeros(2, dtype=int)

        def reset(self, i, start):
            self.t[i] = 0
            return np.zeros(4, dtype=np.float32), np.zeros(2)

        def step(self, actions, active):
            self.t += active
            done = self.t >= 3
            return (np.ones((2, 4), dtype=np.float32), np.ones(2),
                    np.array([False, done[1]]), np.array([done[0], False]))

    learner = StackedDQN([0, 1], 4, 2, DQNConfig(hidden=(8,), learning_starts=10**6))
    run_lockstep(Corridor(), learner, [0, 1], episodes=2)
    terminated = learner.buffer[:, :6, -1]
    assert terminated[0].tolist() == [0.0] * 6  # truncation is not terminal: it bootstraps
    assert terminated[1].tolist() == [0, 0, 1, 0, 0, 1]
    y = learner.targets(torch.zeros(2, 1, 4), torch.ones(2, 1), terminated[:, 2:3])
    assert y[1, 0] == 1.0 and y[0, 0] != 1.0


def test_zoo_preset_reads_the_zoo_recipe():
    from replication.envs.registry import ZOO_STEPS, zoo_dqn

    zoo = zoo_dqn("cartpole")
    assert (zoo.hidden, zoo.learning_rate, zoo.train_freq, zoo.gradient_steps) == (
        (256, 256), 2.3e-3, 256, 128)
    assert zoo.exploration_steps == 0.16 * ZOO_STEPS["cartpole"] and zoo.target_update_interval == 10
    with pytest.raises(ValueError, match="no DQN recipe for 'highway'"):
        zoo_dqn("highway")


def _autograd_update(learner, batch, mask):
    """The update as it was written before `replication.fast.kernels.dqn_step` and the fused Adam
    kernels: autograd for the gradient (through the portable products, `dqn.forward_autograd`),
    one torch kernel per Adam operation, the correctly rounded square root."""
    import math

    from replication.dqn import forward_autograd as forward
    from replication.matmul import sqrt

    c = learner.config
    b_obs, b_next, b_act, b_rew, b_term = batch
    y = learner.targets(b_next, b_rew, b_term)
    flat = learner.flat.clone().requires_grad_()
    layers = learner._views(flat)
    q = forward(layers, b_obs).gather(-1, b_act[..., None])[..., 0]
    per_seed = torch.nn.functional.smooth_l1_loss(q, y, reduction="none").mean(-1)
    grads = torch.autograd.grad((per_seed * mask).sum(), layers)
    grad = torch.cat([g.flatten(1) for g in grads], 1)
    norms = sqrt(grad.pow(2).sum(1, keepdim=True))
    grad.mul_(torch.clamp(c.max_grad_norm / (norms + 1e-6), max=1.0))
    b1, b2, step = 0.9, 0.999, learner.adam_step + 1
    step_size = c.lr(learner.t) / (1 - b1 ** step)
    root_correction = math.sqrt(1 - b2 ** step)
    m, v, flat = learner.adam_m.clone(), learner.adam_v.clone(), flat.detach()
    m.mul_(b1).add_(grad * (1 - b1))
    v.mul_(b2).add_((grad * grad).mul_(1 - b2))
    denom = sqrt(v).div_(root_correction).add_(c.adam_eps)
    flat.sub_((m / denom).mul_(step_size))
    return flat, m, v


@pytest.mark.parametrize("variant", [{}, {"double_q": True, "hidden": (17, 5)},
                                     {"max_grad_norm": 0.05, "hidden": (33,)},
                                     {"learning_rate_final": 1e-4, "learning_rate_steps": 50}])
def test_the_one_call_update_equals_autograd_and_torch_kernels_bitwise(variant):
    """300 updates of 3 seeds (one masked out half the time), each compared bit for bit with the
    autograd + torch-kernel update from the same state: gradients, clipping, moments, weights."""
    from replication.dqn import StackedDQN

    config = DQNConfig(**variant)
    learner = StackedDQN([0, 1, 2], 4, 2, config)
    g = torch.Generator().manual_seed(2)
    zeros = 0  # second moments of exactly 0 (units that never fire): sqrt(0), then + eps
    for step in range(300):
        learner.t = 10 + step
        batch = (3 * torch.randn(3, 64, 4, generator=g) - 2, 3 * torch.randn(3, 64, 4, generator=g),
                 torch.randint(0, 2, (3, 64), generator=g), torch.randn(3, 64, generator=g),
                 (torch.rand(3, 64, generator=g) < 0.3).float())
        mask = torch.tensor([1.0, float(step % 2), 1.0])
        expected = _autograd_update(learner, batch, mask)
        learner.update(batch, mask)
        for ours, theirs in zip((learner.flat, learner.adam_m, learner.adam_v), expected):
            assert torch.equal(ours, theirs), step
        zeros += int((learner.adam_v == 0).sum())
        if step % 25 == 0:
            learner.target_flat = learner.flat.clone()
    assert not torch.equal(learner.flat[1], learner.flat[0])
    assert zeros > 0


def test_the_update_without_rewrites_is_autograd_and_torch_kernels(monkeypatch):
    """Where torch is not the proven version (`fused_step` declines), the update is torch's own
    code: the same bytes as the reference update."""
    import replication.dqn as dqn

    monkeypatch.setattr(dqn, "fused_step", lambda *args: False)
    learner = dqn.StackedDQN([0, 1], 4, 2, DQNConfig(hidden=(9, 7)))
    g = torch.Generator().manual_seed(3)
    for step in range(20):
        learner.t = 10 + step
        batch = (torch.randn(2, 64, 4, generator=g), torch.randn(2, 64, 4, generator=g),
                 torch.randint(0, 2, (2, 64), generator=g), torch.randn(2, 64, generator=g),
                 (torch.rand(2, 64, generator=g) < 0.3).float())
        mask = torch.tensor([1.0, float(step % 2)])
        expected = _autograd_update(learner, batch, mask)
        learner.update(batch, mask)
        for ours, theirs in zip((learner.flat, learner.adam_m, learner.adam_v), expected):
            assert torch.equal(ours, theirs), step


def test_replay_batch_rows_are_each_seeds_own_uniform_draws():
    from replication.dqn import StackedDQN

    learner = StackedDQN([0, 1, 2], 4, 2, DQNConfig(buffer_size=100, batch_size=8))
    learner.buffer = torch.randn(learner.buffer.shape, generator=torch.Generator().manual_seed(0))
    learner.t = 70
    u = np.random.default_rng(0).random((3, 8))
    learner._replay_uniforms.draw = lambda: u
    buffers = learner.buffer.clone()
    learner.keep(np.array([True, False, True]))  # the slots are seeds 0 and 2 now
    obs, nxt, act, rew, term = learner._replay_batch()
    index = (u[[0, 2]] * 70).astype(np.int64)
    expected = buffers[torch.tensor([[0], [2]]), torch.as_tensor(index)]
    assert torch.equal(obs, expected[..., :4]) and torch.equal(nxt, expected[..., 4:8])
    assert torch.equal(act, expected[..., 8].long()) and torch.equal(term, expected[..., 10])


def test_visited_states_keep_each_seeds_rows_in_order_across_growth():
    from replication.experiment.lockstep import _VisitedStates

    visited = _VisitedStates(3)
    obs = np.arange(3 * 2, dtype=np.float32).reshape(3, 2)
    expected = {0: [], 2: []}
    for step in range(600):  # past the first capacity (256) twice
        seeds = np.array([0, 2]) if step % 3 else np.array([2])
        visited.append(obs + step, seeds)
        for i in seeds:
            expected[int(i)].append(obs[i] + step)
    assert visited.count.tolist() == [400, 0, 600]
    states = visited.take(2)
    assert states.dtype == np.float64 and np.array_equal(states, np.array(expected[2]))
    assert visited.count[2] == 0 and np.array_equal(visited.take(0), np.array(expected[0]))


def _numpy_epsilon_greedy(q, slots, u, epsilon, n_actions, active):
    """The acting step as numpy and torch compute it (before `kernels.epsilon_greedy`)."""
    greedy = np.zeros(len(u), dtype=np.int64)
    greedy[slots] = torch.from_numpy(q).argmax(-1).numpy()
    random = (u[:, 1] * n_actions).astype(np.int64)
    actions = np.where(u[:, 0] < epsilon, random, greedy)
    actions[~active] = 0
    return actions


@pytest.mark.parametrize("n_actions", [2, 3, 5])
def test_epsilon_greedy_kernel_equals_torch_argmax_and_numpy_draws(n_actions):
    """Ties (the first largest wins), nans (the first nan wins, as torch's argmax), seeds
    without a row, inactive seeds and every epsilon: the same actions as the numpy/torch code."""
    from replication.fast.kernels import epsilon_greedy

    rng = np.random.default_rng(0)
    for trial in range(400):
        n = int(rng.integers(1, 40))
        slots = np.sort(rng.choice(n, size=int(rng.integers(1, n + 1)), replace=False))
        q = rng.integers(-2, 3, size=(len(slots), n_actions)).astype(np.float32)  # many ties
        q[rng.random(q.shape) < 0.05] = np.nan
        u = rng.random((n, 2))
        epsilon = float(rng.choice([0.0, 0.05, rng.random(), 1.0]))
        active = rng.random(n) < 0.8
        ours = np.empty(n, dtype=np.int64)
        epsilon_greedy(q, slots, u, epsilon, n_actions, active, ours)
        assert np.array_equal(ours, _numpy_epsilon_greedy(q, slots, u, epsilon, n_actions,
                                                          active)), trial


@pytest.mark.parametrize("dtypes", [(np.float32, np.float32, bool), (np.float64, np.float64, bool),
                                    (np.float32, np.float64, np.float64)])
def test_stored_transitions_round_as_numpy_concatenation_then_torch_cast(dtypes):
    """`kernels.store_transitions` writes what ``torch.as_tensor(np.concatenate(...),
    float32)`` wrote: float64 observations and rewards rounded once, actions and flags exact."""
    from replication.fast.kernels import store_transitions

    obs_type, reward_type, flag_type = dtypes
    rng = np.random.default_rng(1)
    buffer = np.zeros((7, 5, 2 * 3 + 3), np.float32)
    for position in range(5):
        obs = (rng.standard_normal((7, 3)) * 1e3).astype(np.float32)
        nxt = (rng.standard_normal((7, 3)) * 1e3).astype(obs_type)
        actions, rewards = rng.integers(0, 5, 7), (rng.standard_normal(7) / 3).astype(reward_type)
        flags = (rng.random(7) < 0.5).astype(flag_type)
        store_transitions(buffer, position, obs, nxt, actions, rewards, flags)
        row = np.concatenate([obs, nxt, actions[:, None], rewards[:, None], flags[:, None]], 1)
        expected = torch.as_tensor(row, dtype=torch.float32).numpy()
        assert np.array_equal(buffer[:, position].view(np.int32), expected.view(np.int32))
