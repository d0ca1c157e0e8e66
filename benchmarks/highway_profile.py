"""Where our highway-env step spends its time: ``python benchmarks/highway_profile.py [--steps 600]``.

Steps our ``highway-fast-v0`` (`replication.envs.highway.make_highway`, default config, random
actions, the reset seeds of ``benchmarks/highway.py``) under cProfile and sums each function's
own time (cProfile's ``tottime``, so the shares add up to 100 %) into the parts of a simulation
step named in `PARTS`, by the function's name and module. Prints the table that
``benchmarks/highway_profile_result.md`` holds. Shares, not times, are the result: they hold
under cProfile's overhead to the extent that it is the same per call.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats

import numpy as np

from replication.envs.highway import make_highway

PARTS = (
    ("neighbour search", ("neighbour_vehicles", "_candidates", "_lanes_offsets", "__init__@fast/highway")),
    ("lane coordinates", ("local_coordinates", "_coordinates", "position@lane", "heading_at",
                          "on_lane", "local_angle", "distance_with_heading", "lane_distance_to")),
    ("closest lane", ("get_closest_lane_index", "get_lane")),
    ("IDM and MOBIL", ("_idm_act", "_idm_acceleration", "_idm_desired_gap", "change_lane_policy",
                       "mobil", "follow_road", "do_every", "side_lanes", "is_reachable_from")),
    ("steering and speed control", ("_steering_control", "speed_control", "wrap_to_pi",
                                    "not_zero", "_clip", "act@controller", "act@kinematics",
                                    "clip_actions")),
    ("kinematic step", ("step@kinematics", "step@behavior", "on_state_update", "_cached_direction",
                        "_cached_velocity", "step@controller")),
    ("collisions", ("_near_pairs", "handle_collisions", "_is_colliding", "step@fast/highway")),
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


def profile(steps: int) -> dict[str, float]:
    env, _ = make_highway("highway-fast-v0")
    actions = np.random.default_rng(0).integers(5, size=steps)
    profiler, episode, done = cProfile.Profile(), 0, True
    for a in actions:
        if done:
            env.reset(seed=episode)
            episode += 1
        profiler.enable()
        _, _, terminated, truncated, _ = env.step(int(a))
        profiler.disable()
        done = terminated or truncated
    shares: dict[str, float] = {}
    for (filename, _, name), row in pstats.Stats(profiler).stats.items():
        part = part_of(filename, name)
        shares[part] = shares.get(part, 0.0) + row[2]
    total = sum(shares.values())
    return {p: s / total for p, s in sorted(shares.items(), key=lambda kv: -kv[1])}


def table(shares: dict[str, float], steps: int) -> str:
    lines = ["| part of the step | share of the time |", "|---|---|"]
    lines += [f"| {part} | {100 * share:.1f} % |" for part, share in shares.items()]
    return ("\n".join(lines) + f"\n\n{steps} steps of our `highway-fast-v0`, random actions, "
            "cProfile's own time per function summed by part (`python "
            f"benchmarks/highway_profile.py --steps {steps}`).\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600, help="env steps profiled")
    parser.add_argument("--out", help="also write the table to this file")
    args = parser.parse_args()
    text = table(profile(args.steps), args.steps)
    print(text, end="")
    if args.out:
        from pathlib import Path

        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
