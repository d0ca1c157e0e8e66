"""Our lockstep DQN against stable-baselines3's DQN, same hyperparameters, on CartPole-v1:
``python benchmarks/dqn.py [--seeds 50] [--sb3-seeds 10] [--episodes 1000]``.

Prints, from this one invocation on this machine:

* per-seed training throughput: env steps per second of ours training `--seeds` seeds batched in
  one process on one core, against SB3 training one seed at a time on one core (target >= 20x);
* learning parity: the mean return of episodes 901-1000 (the last 100) per seed, averaged over
  seeds with a 95 % bootstrap interval (scipy.stats.bootstrap), for both; ours must not be below
  SB3's interval.

SB3's seeds run two at a time in separate processes (each timed on its own core).
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import numpy as np
from scipy.stats import bootstrap

from replication.dqn import DQNConfig
from replication.engine import train_dqn
from replication.tasks import CartPoleTask

TARGET_RATIO = 20.0


def sb3_run(seed: int, episodes: int, config: DQNConfig) -> tuple[list[float], int, float]:
    """One SB3 DQN seed until `episodes` episodes: (returns, env steps, seconds)."""
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)

    class StopAfterEpisodes(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.returns: list[float] = []

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info:
                    self.returns.append(float(info["episode"]["r"]))
            return len(self.returns) < episodes

    total = 10**7  # an upper bound; the callback stops at the episode count
    model = DQN(
        "MlpPolicy", make_vec_env("CartPole-v1", n_envs=1, seed=seed),
        learning_rate=config.learning_rate, buffer_size=config.buffer_size,
        learning_starts=config.learning_starts, batch_size=config.batch_size, tau=1.0,
        gamma=config.gamma, train_freq=config.train_freq, gradient_steps=config.gradient_steps,
        target_update_interval=config.target_update_interval,
        exploration_fraction=config.exploration_steps / total,
        exploration_initial_eps=config.exploration_initial_eps,
        exploration_final_eps=config.exploration_final_eps, max_grad_norm=config.max_grad_norm,
        policy_kwargs={"net_arch": list(config.hidden)}, seed=seed, device="cpu", verbose=0,
    )
    callback = StopAfterEpisodes()
    start = time.perf_counter()
    model.learn(total, callback=callback)
    return callback.returns[:episodes], int(model.num_timesteps), time.perf_counter() - start


def interval(values: np.ndarray) -> tuple[float, float, float]:
    ci = bootstrap((values,), np.mean, confidence_level=0.95, n_resamples=10_000,
                   random_state=0).confidence_interval
    return float(values.mean()), float(ci.low), float(ci.high)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50, help="seeds batched in our run")
    parser.add_argument("--sb3-seeds", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=1000)
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    config = DQNConfig()
    last = min(100, args.episodes)

    seeds = list(range(args.seeds))
    start = time.perf_counter()
    ours, _, _ = train_dqn(CartPoleTask(seeds), seeds, args.episodes, config, k=100,
                        states_per_batch=2000)
    ours_s = time.perf_counter() - start
    ours_steps = sum(e["length"] for e in ours.episodes)
    ours_last = np.array([np.mean([e["return"] for e in ours.episodes
                                   if e["seed"] == s and e["episode"] > args.episodes - last])
                          for s in seeds])

    with ProcessPoolExecutor(max_workers=min(2, os.cpu_count() or 1),
                             mp_context=get_context("spawn")) as pool:
        runs = list(pool.map(sb3_run, range(args.sb3_seeds), [args.episodes] * args.sb3_seeds,
                             [config] * args.sb3_seeds))
    sb3_rate = np.mean([steps / seconds for _, steps, seconds in runs])
    sb3_last = np.array([np.mean(r[-last:]) for r, _, _ in runs])

    ours_rate = ours_steps / ours_s
    ratio = ours_rate / sb3_rate
    print(f"DQNConfig: {config}")
    print(f"\n| | seeds | env steps | seconds | env steps / s (one core) |")
    print("|---|---|---|---|---|")
    print(f"| ours, batched | {args.seeds} | {ours_steps} | {ours_s:.0f} | {ours_rate:.0f} |")
    print(f"| SB3, one seed at a time | {args.sb3_seeds} | {sum(s for _, s, _ in runs)} | "
          f"{sum(t for _, _, t in runs):.0f} | {sb3_rate:.0f} (mean per seed) |")
    print(f"\nthroughput ratio ours/SB3: {ratio:.1f}x (target >= {TARGET_RATIO:.0f}x: "
          f"{'met' if ratio >= TARGET_RATIO else 'missed'})")
    om, olo, ohi = interval(ours_last)
    sm, slo, shi = interval(sb3_last)
    print(f"\nmean return, episodes {args.episodes - last + 1}-{args.episodes} (95 % bootstrap CI):")
    print(f"  ours ({args.seeds} seeds): {om:.1f} [{olo:.1f}, {ohi:.1f}]")
    print(f"  SB3  ({args.sb3_seeds} seeds): {sm:.1f} [{slo:.1f}, {shi:.1f}]")
    print(f"  parity (ours not below SB3's interval): {'yes' if om >= slo else 'NO'}")


if __name__ == "__main__":
    main()
