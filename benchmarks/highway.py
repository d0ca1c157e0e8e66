"""highway-env's own env against our registered subclasses, same seeds and actions:
``python benchmarks/highway.py [--steps 600]``.

For ``highway-fast-v0`` and ``highway-v0`` (their default configs) both envs take the same random
actions from the same reset seeds, step by step in one process, so both see the same machine
load; each step's wall time is added to its env's total, and every observation, reward and
termination is checked equal on the way (the exactness the tests prove over 200 episodes).
Prints env steps per second of each and the ratio (goal on ``highway-fast-v0``: >= 8x, the
fifth study's issue; ``benchmarks/highway_profile.py`` says what it needs).
"""

from __future__ import annotations

import argparse
import time

import replication  # noqa: F401  (first: its code-path pins act before numpy loads)
import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np

from replication.envs.highway import make_highway

TARGET = 8.0


def compare(env_id: str, steps: int) -> tuple[float, float]:
    theirs = gym.make(env_id)
    ours, _ = make_highway(env_id)
    actions = np.random.default_rng(0).integers(5, size=steps)
    seconds = {"theirs": 0.0, "ours": 0.0}
    episode, done = 0, True
    for i, a in enumerate(actions):
        if done:
            theirs.reset(seed=episode)
            ours.reset(seed=episode)
            episode += 1
        out = {}
        for name, env in (("theirs", theirs), ("ours", ours)):
            start = time.perf_counter()
            out[name] = env.step(int(a))
            seconds[name] += time.perf_counter() - start
        t, o = out["theirs"], out["ours"]
        if not (np.array_equal(t[0], o[0]) and t[1:4] == o[1:4]):
            raise AssertionError(f"{env_id}: trajectories differ at step {i}")
        done = t[2] or t[3]
    return steps / seconds["theirs"], steps / seconds["ours"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600, help="env steps per env id (highway-v0: a fifth)")
    args = parser.parse_args()
    import sys

    from replication.experiment.provenance import run_header

    print(run_header(" ".join(["python benchmarks/highway.py", *sys.argv[1:]])))
    print("| env | highway-env's env (steps/s) | ours (steps/s) | speed-up | identical |")
    print("|---|---|---|---|---|")
    for env_id, steps in (("highway-fast-v0", args.steps), ("highway-v0", max(1, args.steps // 5))):
        theirs, ours = compare(env_id, steps)
        print(f"| `{env_id}` ({steps} steps) | {theirs:.1f} | {ours:.1f} | **{ours / theirs:.2f}x** | yes |")
    print(f"\nRandom actions, default configs, one process, both envs stepped alternately "
          f"(`benchmarks/highway.py`). Goal on `highway-fast-v0`: >= {TARGET:.0f}x (the fifth study's issue; the first set 3x, the third 6x). Ours (`replication/fast/highway.py`): "
          "`IndexedRoad` (neighbour search from per-lane tables computed once per simulation "
          "step; every vehicle's lane decisions (MOBIL, the aborts replayed in vehicle order), IDM "
          "acceleration, steering, kinematic step and closest lane at once, in arrays and "
          "`replication/fast/traffic.py`'s numba kernels; collision pre-checks of all pairs at "
          "once, only pairs provably apart skipped; the observation's close-objects query in "
          "arrays), "
          "`MemoStraightLane` (lane coordinates remembered by position within a step, and computed in Python floats where numpy's 2-vector dot rounds as a plain sum of products), "
          "`FastRoadNetwork` (closest lane without np.argmin of a list), `FAST_VEHICLES` "
          "(highway-env's IDM/MOBIL and steering code with scalar clips, where the arrays do not "
          "apply; cached direction and "
          "velocity) and `FastKinematicObservation` (numpy instead of pandas); every float is "
          "highway-env's, and every step above was checked equal.")


if __name__ == "__main__":
    main()
