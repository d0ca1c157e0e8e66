"""Our lockstep DQN against stable-baselines3's DQN, same hyperparameters, on CartPole-v1, on a
fair protocol: ``python benchmarks/dqn.py [--reps 7] [--parity-seeds 20] [--margin 30] ...``.

What is compared: **N seeds trained together by one process (ours) against one seed at a time
(SB3)**, in env steps per second per seed-step. Everything runs in this process's child
processes one after another, each pinned to the same single core (``os.sched_setaffinity``) with
one torch thread and denormals flushed (ours sets that in `train_learner`; SB3 gets the same), so no
two timed trainings ever compete for a core. The one exception is untimed: the SB3 seeds of the
parity test, whose returns alone are used, train one per core at once (a seed's returns do not
depend on its speed).

1. **Throughput**, `--reps` pairs of runs: ours trains `--seeds` seeds batched for
   `--throughput-episodes` episodes, then SB3 one seed for as many episodes; the ratio is the
   median of the pairs' ratios (`paired_ratio`), since the host's speed drifts between runs.
2. **Learning parity**, decided by a margin fixed before any run (`--margin`, return points), on
   two per-seed measures of `--parity-seeds` seeds of each (`PARITY_METRICS`: the mean return of
   episodes 901-1000, and the mean over all 1000 episodes), each with the 95 % bootstrap interval
   (scipy.stats.bootstrap, independent samples) of the difference ours - SB3. Parity is shown when
   the whole interval lies inside [-margin, +margin]; "not shown" otherwise (a wide interval is not
   a difference either).
3. **The zoo preset** (`replication.envs.registry.zoo_dqn("cartpole")`: 256x256, 128 gradient steps every 256 env steps)
   on its 5e4-step budget: ours `--zoo-seeds` batched against SB3 one seed at a time
   (`--zoo-sb3-seeds`), the throughput ratio where the compute per step is larger.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import replication  # noqa: F401  (first: its code-path pins act before numpy loads)
import numpy as np
from scipy.stats import bootstrap

from replication.dqn import DQNConfig
from replication.envs.registry import ZOO_STEPS, zoo_dqn
from replication.experiment.provenance import run_header

TARGET_RATIO = 25.0
CORE = sorted(os.sched_getaffinity(0))[0]


def _pin() -> None:
    import torch

    os.sched_setaffinity(0, {CORE})  # this process's core (`_init_core` sets it in parity workers)
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)


def sb3_run(seed: int, episodes: int | None, steps: int | None,
            config: DQNConfig) -> tuple[list[float], int, float]:
    """One SB3 DQN seed for `episodes` episodes or `steps` env steps: (returns, env steps, s)."""
    _pin()
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    class Stop(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.returns: list[float] = []

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info:
                    self.returns.append(float(info["episode"]["r"]))
            return episodes is None or len(self.returns) < episodes

    total = steps or 10**7  # with an episode count: an upper bound the callback stops before
    model = DQN(
        "MlpPolicy", make_vec_env("CartPole-v1", n_envs=1, seed=seed),
        learning_rate=config.learning_rate, buffer_size=config.buffer_size,
        learning_starts=config.learning_starts, batch_size=config.batch_size, tau=config.tau,
        gamma=config.gamma, train_freq=config.train_freq, gradient_steps=config.gradient_steps,
        target_update_interval=config.target_update_interval,
        exploration_fraction=config.exploration_steps / total,
        exploration_initial_eps=config.exploration_initial_eps,
        exploration_final_eps=config.exploration_final_eps, max_grad_norm=config.max_grad_norm,
        policy_kwargs={"net_arch": list(config.hidden)}, seed=seed, device="cpu", verbose=0,
    )
    callback = Stop()
    start = time.perf_counter()
    model.learn(total, callback=callback)
    return callback.returns, int(model.num_timesteps), time.perf_counter() - start


def ours_run(seeds: list[int], episodes: int | None, steps: int | None,
             config: DQNConfig) -> tuple[dict[int, list[float]], int, float]:
    """Our batched DQN on `seeds`: (returns per seed, env steps of all seeds, seconds)."""
    _pin()
    from replication.experiment.config import NO_EPISODE_LIMIT
    from replication.experiment.training import train_learner
    from replication.envs.tasks import CartPoleTask

    start = time.perf_counter()
    result, _, _ = train_learner(CartPoleTask(seeds), seeds, episodes or NO_EPISODE_LIMIT, config,
                             k=100, states_per_batch=2000, max_steps=steps)
    seconds = time.perf_counter() - start
    returns = {s: [e["return"] for e in result.episodes if e["seed"] == s] for s in seeds}
    return returns, sum(e["length"] for e in result.episodes), seconds


def _child(function, *args):
    """`function(*args)` in a fresh process pinned to the benchmark core, one at a time."""
    with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as pool:
        return pool.submit(function, *args).result()


def _init_core(cores) -> None:
    """A parity worker takes a core of its own from the queue `cores` (`_pin` then pins to it)."""
    global CORE
    CORE = cores.get()


def _learning_runs(function, calls: list[tuple]) -> list:
    """`function(*call)` for each call, for runs whose returns (not their times) are used: one
    worker process per core, each pinned to its own core. A run's returns do not depend on its
    speed or on the other runs (same seed, same returns), so this only saves time."""
    context, available = get_context("spawn"), sorted(os.sched_getaffinity(0))
    cores = context.SimpleQueue()  # handed to each worker at its start (no manager process)
    for core in available:
        cores.put(core)
    with ProcessPoolExecutor(max_workers=len(available), mp_context=context,
                             initializer=_init_core, initargs=(cores,)) as pool:
        return list(pool.map(function, *zip(*calls)))


def throughput(reps: int, config: DQNConfig, episodes: int | None, steps: int | None,
               seeds: int, sb3_seeds: int) -> tuple[list[float], list[float]]:
    """Env steps per second of `reps` runs of ours and of ``max(reps, sb3_seeds)`` SB3 seeds,
    ours and SB3 alternating (the first `reps` of each are pairs run back to back)."""
    ours, sb3 = [], []
    for rep in range(max(reps, sb3_seeds)):
        if rep < reps:
            _, n, seconds = _child(ours_run, list(range(seeds)), episodes, steps, config)
            ours.append(n / seconds)
        _, n, seconds = _child(sb3_run, rep, episodes, steps, config)
        sb3.append(n / seconds)
    return ours, sb3


def paired_ratio(ours: list[float], sb3: list[float]) -> float:
    """The median over the back-to-back pairs of ours / SB3: a drift of the host's speed from
    minute to minute (shared machines) touches both runs of a pair alike."""
    return float(np.median([o / s for o, s in zip(ours, sb3)]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50, help="seeds batched in our throughput runs")
    parser.add_argument("--reps", type=int, default=7, help="pairs of throughput runs")
    parser.add_argument("--throughput-episodes", type=int, default=300)
    parser.add_argument("--parity-seeds", type=int, default=20, help="seeds of each for parity")
    parser.add_argument("--episodes", type=int, default=1000, help="episodes of the parity runs")
    parser.add_argument("--margin", type=float, default=30.0,
                        help="equivalence margin of the parity test, return points")
    parser.add_argument("--zoo-seeds", type=int, default=10)
    parser.add_argument("--zoo-reps", type=int, default=3, help="pairs of zoo throughput runs")
    parser.add_argument("--zoo-sb3-seeds", type=int, default=3)
    parser.add_argument("--zoo-steps", type=int, default=ZOO_STEPS["cartpole"],
                        help="env steps of the zoo runs (the zoo's budget)")
    args = parser.parse_args()
    config = DQNConfig()
    print(run_header("python benchmarks/dqn.py"))
    print(f"DQNConfig: {config}\n\nAll runs pinned to core {CORE}, one at a time, one torch "
          "thread, denormals flushed. Ours: N seeds trained together; SB3: one seed at a time; "
          "env steps per second per seed-step.\n")
    ours, sb3 = throughput(args.reps, config, args.throughput_episodes, None, args.seeds,
                           args.reps)
    ratio = paired_ratio(ours, sb3)
    print("| | runs | median env steps / s | all runs |\n|---|---|---|---|")
    print(f"| ours, {args.seeds} seeds batched, {args.throughput_episodes} episodes | {len(ours)} | "
          f"{np.median(ours):.0f} | {', '.join(f'{r:.0f}' for r in ours)} |")
    print(f"| SB3, one seed, {args.throughput_episodes} episodes | {len(sb3)} | {np.median(sb3):.0f} | "
          f"{', '.join(f'{r:.0f}' for r in sb3)} |")
    print(f"\n**throughput ratio ours / SB3: {ratio:.1f}x** (the median of the {len(ours)} pairs' "
          f"ratios, each pair run back to back; target >= {TARGET_RATIO:.0f}x: "
          f"{'met' if ratio >= TARGET_RATIO else 'missed'})\n")
    parity(args, config)
    zoo = zoo_dqn("cartpole")
    z_ours, z_sb3 = throughput(args.zoo_reps, zoo, None, args.zoo_steps, args.zoo_seeds,
                               args.zoo_sb3_seeds)
    print(f"\nzoo preset ({args.zoo_steps} env steps; ours {args.zoo_seeds} seeds batched): "
          f"ours {np.median(z_ours):.0f}, SB3 {np.median(z_sb3):.0f} env steps / s per seed-step: "
          f"**{paired_ratio(z_ours, z_sb3):.1f}x** (the median of the pairs' ratios)")


PARITY_METRICS = {
    "last": "mean return of episodes {first}-{n}",
    "all": "mean return of episodes 1-{n} (the area under the training curve, per episode)",
}
"""The two parity tests, each on per-seed values, both with the margin `--margin`:

- ``last`` was the only test in this file's first versions. At 20 seeds it could not decide:
  its interval was [-52.9, +87.2] (the collapses of CartPole DQN make the last 100 episodes vary
  from seed to seed: their standard deviation over seeds is 118 in `01_cartpole`'s 50 baseline
  runs), so it would need about 120 seeds of each to show parity within +-30 even if the two were
  equal.
- ``all`` was added later, before any run of it, for that reason: the same runs' mean over all
  episodes varies far less (standard deviation 37 over the same 50 runs), and it is the measure the
  learners study (`03_learners`) uses for a learner as a whole. Both are printed; neither replaces
  the other."""


def _parity_line(metric: str, ours: np.ndarray, sb3: np.ndarray, margin: float, label: str) -> str:
    diff = lambda a, b, axis=-1: a.mean(axis=axis) - b.mean(axis=axis)  # noqa: E731
    ci = bootstrap((ours, sb3), diff, vectorized=True, n_resamples=10_000, confidence_level=0.95,
                   method="percentile", random_state=0).confidence_interval
    shown = -margin <= ci.low and ci.high <= margin
    return (f"- {label} (`{metric}`), {len(ours)} seeds each: ours "
            f"{ours.mean():.1f}, SB3 {sb3.mean():.1f}; difference {diff(ours, sb3):+.1f} "
            f"[{ci.low:+.1f}, {ci.high:+.1f}] (95 % percentile bootstrap, independent samples): "
            f"parity {'**shown**' if shown else '**not shown**'}")


def parity(args: argparse.Namespace, config: DQNConfig) -> None:
    last = min(100, args.episodes)
    seeds = list(range(args.parity_seeds))
    returns, _, _ = _child(ours_run, seeds, args.episodes, None, config)
    runs = _learning_runs(sb3_run, [(s, args.episodes, None, config) for s in seeds])
    per_seed = {"ours": [returns[s] for s in seeds], "sb3": [run[0] for run in runs]}
    print(f"learning parity over {args.episodes} episodes, margin +-{args.margin:.0f} return "
          "points fixed beforehand (`PARITY_METRICS` says when each test was added and why):")
    for metric, window in (("last", slice(-last, None)), ("all", slice(None))):
        ours, sb3 = (np.array([np.mean(r[window]) for r in per_seed[who]]) for who in ("ours", "sb3"))
        label = PARITY_METRICS[metric].format(first=args.episodes - last + 1, n=args.episodes)
        print(_parity_line(metric, ours, sb3, args.margin, label))


if __name__ == "__main__":
    main()
