"""Tests of the step budget and the common greedy evaluation."""

import numpy as np
import pytest
import torch

from replication.envs.adapters import CartPoleAdapter
from replication.experiment.config import TrainConfig
from replication.dqn import DQNConfig
from replication.experiment.training import train_learner
from replication.experiment.evaluation import greedy_returns
from replication.envs.greedy import _stream, evaluate_snapshots
from replication.envs.registry import env_spec
from replication.seeding import rng
from replication.envs.tasks import CartPoleTask

FAST = DQNConfig(hidden=(16,), learning_starts=100, exploration_steps=1_000, buffer_size=5_000,
                 target_update_interval=100)


def test_step_budget_stops_every_seed_at_exactly_that_many_steps():
    seeds = [0, 1, 2]
    result, batches, taken = train_learner(CartPoleTask(seeds), seeds, 10_000, FAST, k=5,
                                       states_per_batch=10_000, max_steps=700, eval_every=4)
    for i, seed in enumerate(seeds):
        rows = [r for r in result.episodes if r["seed"] == seed]
        assert rows and rows[-1]["steps"] <= 700
        assert sum(r["length"] for r in rows) <= 700  # the cut episode is not recorded
        last = [b for b in batches if b["seed"] == seed][-1]
        assert last["episode"] == rows[-1]["episode"]  # a last batch at the last finished one
        stored = sum(len(b["states"]) for b in batches if b["seed"] == seed)
        assert stored == sum(r["length"] for r in rows)  # no state of the cut episode
        snaps = [t for t in taken if t["seed"] == seed]
        assert snaps[-1]["episode"] == rows[-1]["episode"] and snaps[-1]["steps"] == 700
        assert result.final_params[i] is not None


def test_episode_budget_binds_when_it_comes_first():
    result, _, _ = train_learner(CartPoleTask([0]), [0], 5, FAST, k=5, states_per_batch=100,
                             max_steps=10**6)
    assert [r["episode"] for r in result.episodes] == [1, 2, 3, 4, 5]


def test_snapshots_are_taken_every_eval_every_episodes_and_at_the_end():
    _, _, taken = train_learner(CartPoleTask([0, 1]), [0, 1], 10, FAST, k=5, states_per_batch=100,
                            eval_every=4)
    assert sorted((t["seed"], t["episode"]) for t in taken) == [
        (0, 4), (0, 8), (0, 10), (1, 4), (1, 8), (1, 10)]


def test_batched_greedy_evaluation_equals_each_network_alone():
    seeds = [0, 1, 2]
    _, _, taken = train_learner(CartPoleTask(seeds), seeds, 30, FAST, k=10, states_per_batch=100,
                            eval_every=10)
    rows = evaluate_snapshots(env_spec("cartpole").greedy, taken, 4)
    adapter = CartPoleAdapter()
    for s, t in enumerate(taken):
        starts = np.concatenate([adapter.full_states(None, rng(t["seed"], "greedy/starts",
                                                               t["episode"], j), n=1)
                                 for j in range(4)])
        alone = greedy_returns(t["params"], starts)
        batched = [r["return"] for r in rows[4 * s:4 * s + 4]]
        assert np.array_equal(alone, batched), (t["seed"], t["episode"])
    assert len({r["return"] for r in rows}) > 1


def test_greedy_starts_are_paired_across_methods_and_differ_across_episodes():
    snap = {"index": 0, "seed": 5, "episode": 50, "steps": 0}
    other = dict(snap, episode=100)
    first = [rng(5, "greedy/starts", 50, j).random() for j in range(3)]
    assert first == [rng(snap["seed"], "greedy/starts", snap["episode"], j).random()
                     for j in range(3)]
    assert first != [rng(5, "greedy/starts", other["episode"], j).random() for j in range(3)]


def test_greedy_evaluation_refuses_envs_without_it():
    with pytest.raises(ValueError, match="eval_every=0"):
        evaluate_snapshots(None, [], 10)
    assert TrainConfig.default("highway", "baseline").eval_every == 0  # off unless asked for
    assert TrainConfig.default("highway", "baseline", eval_every=7).eval_every == 7


def test_highway_greedy_episodes_are_highway_env_episodes_from_the_paired_streams():
    """Each greedy highway episode is the stacked network's argmax played on its own env,
    reset with the seed of its paired stream: replayed here one env and one network at a time
    through highway-env's own ``highway-fast-v0`` (not our sped-up subclass), it scores the same."""
    import gymnasium as gym
    import highway_env  # noqa: F401

    from replication.dqn import forward, init_params
    from replication.seeding import int_seed

    taken = [{"index": i, "seed": s, "episode": 10 * i, "steps": 0,
              "params": [p[:1] for p in init_params([s], [25, 16, 5])]}
             for i, s in enumerate([3, 4])]
    rows = evaluate_snapshots(env_spec("highway").greedy, taken, 2, env_id="highway-fast-v0")
    for row in rows:
        t = taken[row["index"]]
        env = gym.make("highway-fast-v0")
        obs, _ = env.reset(seed=int_seed(*_stream(t, row["eval"])))
        total, done = 0.0, False
        while not done:
            with torch.no_grad():
                q = forward(t["params"], torch.as_tensor(obs, dtype=torch.float32).reshape(1, 1, -1))
            obs, reward, terminated, truncated, _ = env.step(int(q.argmax(-1).reshape(-1)[0]))
            total, done = total + reward, terminated or truncated
        assert row["return"] == total
    assert len({r["return"] for r in rows}) > 1


def test_step_snapshots_come_every_n_env_steps_for_every_seed_and_at_the_budget():
    seeds = [0, 1]
    _, _, taken = train_learner(CartPoleTask(seeds), seeds, 10_000, FAST, k=5, states_per_batch=100,
                            max_steps=700, eval_every_steps=200)
    assert sorted((t["seed"], t["steps"]) for t in taken) == [
        (s, t) for s in seeds for t in (200, 400, 600, 700)]
    _, _, on_budget = train_learner(CartPoleTask(seeds), seeds, 10_000, FAST, k=5,
                                states_per_batch=100, max_steps=600, eval_every_steps=200)
    assert sorted((t["seed"], t["steps"]) for t in on_budget) == [
        (s, t) for s in seeds for t in (200, 400, 600)]  # the end is not taken twice
    assert all(t["by_steps"] for t in taken)


def test_a_step_snapshot_is_the_network_of_a_run_stopped_at_that_step():
    seeds = [0, 1]
    _, _, taken = train_learner(CartPoleTask(seeds), seeds, 10_000, FAST, k=5, states_per_batch=100,
                            max_steps=700, eval_every_steps=400)
    stopped, _, _ = train_learner(CartPoleTask(seeds), seeds, 10_000, FAST, k=5, states_per_batch=100,
                              max_steps=400)
    for i, seed in enumerate(seeds):
        snap = next(t for t in taken if t["seed"] == seed and t["steps"] == 400)
        episodes = [r["episode"] for r in stopped.episodes if r["seed"] == seed]
        assert snap["episode"] == episodes[-1]  # the seed's finished episodes then
        for a, b in zip(snap["params"], stopped.final_params[i]):
            assert torch.equal(a, b)


def test_step_snapshots_pair_by_step_across_methods_whatever_their_episode_counts():
    a = {"seed": 3, "episode": 12, "steps": 5000, "by_steps": True}
    b = dict(a, episode=40)  # another method: more, shorter episodes in the same steps
    assert [_stream(a, j) for j in range(3)] == [_stream(b, j) for j in range(3)]
    assert _stream(a, 0) != _stream(dict(a, steps=10_000), 0)
    by_episode = dict(a, by_steps=False)
    assert _stream(by_episode, 1) == (3, "greedy/starts", 12, 1)  # the episode cadence's key
    assert _stream(by_episode, 1) != _stream(dict(by_episode, episode=40), 1)


def test_step_batches_store_as_many_states_per_step_whatever_the_episode_lengths():
    seeds = [0, 1]
    result, batches, _ = train_learner(CartPoleTask(seeds), seeds, 10_000, FAST, k=5,
                                   states_per_batch=10_000, max_steps=1000, k_steps=300)
    for seed in seeds:
        mine = [b for b in batches if b["seed"] == seed]
        sizes = [len(b["states"]) for b in mine]
        assert sizes[:3] == [300, 300, 300]  # every window of 300 steps, partial episodes too
        finished = [r for r in result.episodes if r["seed"] == seed]
        labels = [b["episode"] for b in mine]
        assert labels == sorted(set(labels))  # one batch per label, increasing
        assert labels[-1] == finished[-1]["episode"]
        assert sum(sizes) <= 1000
    _, capped, _ = train_learner(CartPoleTask([0]), [0], 10_000, FAST, k=5, states_per_batch=100,
                             max_steps=600, k_steps=300)
    assert [len(b["states"]) for b in capped] == [100, 100]  # the subsample cap applies


def test_a_step_batch_shorter_than_an_episode_is_refused():
    with pytest.raises(ValueError, match="k_steps=3: seed 0 finished no episode"):
        train_learner(CartPoleTask([0]), [0], 10_000, FAST, k=5, states_per_batch=100,
                  max_steps=100, k_steps=3)
    with pytest.raises(ValueError, match="k_steps=500 must exceed the longest acrobot episode"):
        TrainConfig.default("acrobot", "baseline", k_steps=500)


def test_snapshots_evaluated_together_score_as_each_evaluated_alone():
    """Greedy returns do not depend on how many snapshots share the stacked network: their
    products are `replication.matmul`'s, row by row."""
    from replication.dqn import init_params
    from replication.envs.greedy import cartpole_returns, evaluate_snapshots

    taken = [{"index": i, "seed": s, "episode": 50 * i, "steps": 0,
              "params": [p[:1] for p in init_params([s], [4, 64, 64, 2])]}
             for i, s in enumerate([3, 4, 5, 6, 7])]
    together = evaluate_snapshots(cartpole_returns, taken, 3)
    alone = [row for t in taken for row in evaluate_snapshots(cartpole_returns, [t], 3)]
    assert together == alone and len({r["return"] for r in together}) > 1
