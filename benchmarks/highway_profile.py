"""Where our highway-env step spends its time, and what a target speed-up needs:
``python benchmarks/highway_profile.py [--steps 600] [--target 8]``.

Steps our ``highway-fast-v0`` (`replication.envs.highway.make_highway`, default config, random
actions, the reset seeds of ``benchmarks/highway.py``) under cProfile and sums each function's
own time (cProfile's ``tottime``, so the shares add up to 100 %) into the parts of a simulation
step named in `PARTS`, by the function's name and module. Shares, not times, are the result: they
hold under cProfile's overhead to the extent that it is the same per call. Then measures today's
ratio to highway-env's own env in the same run (``benchmarks/highway.py``'s `compare`) and says
what `--target` needs (`needs`): how much of today's step must go, what the ratio would be if
the largest parts took no time at all (Amdahl's bound), and how many Python calls a vehicle
costs per simulation step. Prints what ``benchmarks/highway_profile_result.md`` holds.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats

import sys
from pathlib import Path

import replication  # noqa: F401  (first: its code-path pins act before numpy loads)
import numpy as np

from replication.envs.highway import make_highway

sys.path.insert(0, str(Path(__file__).resolve().parent))
import highway as bench  # noqa: E402  (benchmarks/highway.py: the ratio to highway-env's env)

PARTS = (
    ("neighbour search and the act's scene", ("neighbour_vehicles", "_candidates", "_lanes_offsets",
                                              "__init__@fast/highway", "neighbours@fast/highway",
                                              "neighbours@fast/traffic",
                                              "lane_scene@fast/traffic")),
    ("lane coordinates", ("local_coordinates", "_coordinates", "position@lane", "heading_at",
                          "on_lane", "local_angle", "distance_with_heading", "lane_distance_to",
                          "_rows_of")),
    ("closest lane", ("get_closest_lane_index", "get_lane", "_closest_lanes", "_lane_table",
                      "closest_lanes@fast/traffic")),
    ("IDM and MOBIL", ("_idm_act", "_idm_finish", "_act_all", "_idm_acceleration",
                       "_idm_desired_gap", "change_lane_policy", "mobil", "follow_road",
                       "do_every", "past_end", "side_lanes", "is_reachable_from",
                       "_lane_decisions",
                       "_mobil_all", "_aborts", "_idm_accelerations", "accelerations@fast/highway",
                       "accelerations@fast/traffic",
                       "_constants", "_wanted_speed")),
    ("steering and speed control", ("_steering_control", "_steering_all",
                                    "steering@fast/traffic", "speed_control",
                                    "wrap_to_pi", "not_zero", "_clip", "act@controller",
                                    "act@kinematics", "clip_actions")),
    ("kinematic step", ("step@kinematics", "step@behavior", "on_state_update", "_step_all",
                        "_cached_direction", "_cached_velocity", "step@controller")),
    ("collisions", ("_near_pairs", "near_pairs@fast/traffic", "handle_collisions",
                    "_is_colliding", "step@fast/highway")),
    ("observation", ("observe", "_row", "_ranges", "close_objects_to", "lmap")),
    ("built-ins called by the parts above (dict, abs, max, numpy's scalar math)",
     ("<built-in", "<method", "numpy")),
)
"""(part, patterns): a function belongs to the first part one of whose patterns matches it,
``name`` or ``name@path-fragment`` (its file path contains the fragment)."""


def part_of(filename: str, name: str) -> str:
    for part, patterns in PARTS:
        for pattern in patterns:
            func, _, where = pattern.partition("@")
            if func.startswith("<") and (filename.startswith("~") or name.startswith(func)):
                return part
            if func == "numpy" and "/numpy/" in filename:
                return part
            if name == func and (not where or where in filename):
                return part
    return "everything else (env step, reward, wrappers, Python overhead)"


def profile(steps: int) -> tuple[dict[str, float], float]:
    """(part -> share of the time, Python calls per vehicle and simulation step)."""
    env, _ = make_highway("highway-fast-v0")
    actions = np.random.default_rng(0).integers(5, size=steps)
    profiler, episode, done, vehicle_steps = cProfile.Profile(), 0, True, 0
    frames = env.unwrapped.config["simulation_frequency"] // env.unwrapped.config["policy_frequency"]
    for a in actions:
        if done:
            env.reset(seed=episode)
            episode += 1
        vehicle_steps += frames * len(env.unwrapped.road.vehicles)
        profiler.enable()
        _, _, terminated, truncated, _ = env.step(int(a))
        profiler.disable()
        done = terminated or truncated
    shares: dict[str, float] = {}
    calls = 0
    for (filename, _, name), row in pstats.Stats(profiler).stats.items():
        part = part_of(filename, name)
        shares[part] = shares.get(part, 0.0) + row[2]
        calls += row[1]  # every call, recursive ones included
    total = sum(shares.values())
    ordered = {p: s / total for p, s in sorted(shares.items(), key=lambda kv: -kv[1])}
    return ordered, calls / vehicle_steps


def needs(shares: dict[str, float], ratio: float, target: float) -> list[tuple[str, float, float]]:
    """For the parts in order of share: (the parts up to this one, their summed share, today's
    `ratio` if they took no time at all); the list ends with the first line reaching `target`."""
    named = [(p, s) for p, s in shares.items() if not p.startswith("everything else")]
    out, gone = [], 0.0
    for part, share in named:
        gone += share
        out.append((part, gone, ratio / (1 - gone) if gone < 1 else float("inf")))
        if out[-1][2] >= target:
            break
    return out


def table(shares: dict[str, float], steps: int) -> str:
    lines = ["| part of the step | share of the time |", "|---|---|"]
    lines += [f"| {part} | {100 * share:.1f} % |" for part, share in shares.items()]
    return ("\n".join(lines) + f"\n\n{steps} steps of our `highway-fast-v0`, random actions, "
            "cProfile's own time per function summed by part (`python "
            f"benchmarks/highway_profile.py --steps {steps}`).\n")


def needs_text(shares: dict[str, float], calls: float, theirs: float, ours: float,
               target: float, steps: int) -> str:
    ratio = ours / theirs
    lines = [f"\n### What {target:g}x needs\n",
             f"Today, in the same run: highway-env's `highway-fast-v0` {theirs:.1f} steps/s, ours "
             f"{ours:.1f} steps/s, **{ratio:.2f}x** ({steps} random-action steps each, "
             f"`benchmarks/highway.py`'s `compare`). {target:g}x needs "
             f"**{100 * max(0.0, 1 - ratio / target):.0f} %** of today's step gone. Our step makes "
             f"**{calls:.0f} Python calls per vehicle and simulation step** (cProfile's count, "
             "built-ins included).\n",
             "| if these parts took no time at all | their share | the ratio (Amdahl's bound) |",
             "|---|---|---|"]
    rows = needs(shares, ratio, target)
    lines += [f"| {' + '.join(p.split(' (')[0] for p, _, _ in rows[:i + 1])} | "
              f"{100 * gone:.1f} % | {bound:.2f}x |" for i, (_, gone, bound) in enumerate(rows)]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600, help="env steps profiled")
    parser.add_argument("--target", type=float, default=8.0, help="the speed-up asked for")
    parser.add_argument("--out", help="also write the table to this file")
    args = parser.parse_args()
    if args.steps < 1 or args.target <= 1:
        parser.error(f"--steps must be positive and --target above 1, got {args.steps} and "
                     f"{args.target}")
    from replication.experiment.provenance import run_header

    head = run_header(" ".join(["python benchmarks/highway_profile.py", *sys.argv[1:]]))
    shares, calls = profile(args.steps)
    theirs, ours = bench.compare("highway-fast-v0", args.steps)
    text = head + "\n" + table(shares, args.steps) + needs_text(shares, calls, theirs, ours,
                                                                args.target, args.steps)
    print(text, end="")
    if args.out:
        from pathlib import Path

        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
