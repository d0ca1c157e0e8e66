"""SHA-256 digests of a reference computation: the cross-machine check of "same seed, same bytes".

`compute` runs a small but complete pipeline into a folder and digests every table it stores: a
CartPole sweep of all four start methods (3 seeds, 300 episodes, greedy evaluation, APC in both
modes: a reference map and per-batch fits), a MountainCar and a highway run of a few episodes.
``tests/reference_digests.json`` holds the digests made on the developers' machine;
``tests/test_digests.py`` recomputes them and names the first table that differs, so on any
other machine it says whether that machine reproduces our bytes.

``python -m replication.tools.digests`` prints the digests (``--write`` rewrites the committed file;
``--only NAME`` computes one part, e.g. ``cartpole/baseline``).
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["PARTS", "compute", "first_difference", "REFERENCE"]

REFERENCE = Path(__file__).resolve().parents[2] / "tests" / "reference_digests.json"
"""The committed digests of the developers' machine."""

SEEDS = (0, 1, 2)
PARTS = ("cartpole/baseline", "cartpole/coverage", "cartpole/uniform", "cartpole/dessca",
         "mountaincar/baseline", "highway/coverage")
"""``env/method`` of each stored run the reference computation digests."""


def _configs() -> dict[str, tuple[Any, Any]]:
    """part -> (TrainConfig, CoverageConfig) of the reference computation."""
    from dataclasses import replace

    from replication.experiment.config import METHODS, CoverageConfig, TrainConfig
    from replication.dqn import DQNConfig

    dqn = DQNConfig(hidden=(64, 64), learning_starts=100, exploration_steps=1_000,
                    buffer_size=5_000, target_update_interval=100)
    cartpole = CoverageConfig(reference_states=1000, per_batch_fit_states=200,
                              reference="pooled", pooled_methods=METHODS)
    small = CoverageConfig(reference_states=300, per_batch_fit_states=60)
    out = {f"cartpole/{m}": (TrainConfig(method=m, episodes=300, k=100, states_per_batch=300,
                                         eval_every=100, eval_episodes=3, dqn=dqn), cartpole)
           for m in METHODS}
    classic = TrainConfig.default("mountaincar", "baseline")
    out["mountaincar/baseline"] = (replace(classic, dqn=replace(classic.dqn, learning_starts=200),
                                           env_steps=1200, k_steps=400, eval_every_steps=600,
                                           eval_episodes=1, states_per_batch=200), small)
    highway = TrainConfig.default("highway", "coverage")
    out["highway/coverage"] = (replace(highway, dqn=replace(highway.dqn, learning_starts=30,
                                                            hidden=(64, 64)),
                                       episodes=6, k=3, states_per_batch=200), small)
    return out


def _digest(frame: Any) -> str:
    buffer = io.BytesIO()
    frame.to_parquet(buffer, index=False)
    return hashlib.sha256(buffer.getvalue()).hexdigest()


def compute(parts: tuple[str, ...] = PARTS, root: Path | None = None) -> dict[str, str]:
    """``part/table`` -> SHA-256 of each stored table (episodes, states, greedy, coverage,
    embeddings) of the reference computation's `parts`, trained and measured into `root` (a
    temporary folder by default). Runs of one env share one sweep, as the notebooks run them."""
    from replication.experiment.engine import run_sweep
    from replication.experiment.results import load

    configs = _configs()
    unknown = set(parts) - set(configs)
    if unknown:
        raise ValueError(f"unknown part(s) {sorted(unknown)}: choose among {PARTS}")
    root = Path(root or tempfile.mkdtemp(prefix="digests-"))
    out: dict[str, str] = {}
    for env in dict.fromkeys(p.split("/")[0] for p in parts):
        mine = [p for p in parts if p.startswith(env + "/")]
        coverage = configs[mine[0]][1]
        if coverage.reference == "pooled":  # the pooled map pools every method of the env
            mine = [p for p in configs if p.startswith(env + "/")]
        trains = [configs[p][0] for p in mine]
        run_sweep(trains, SEEDS, coverage=coverage, root=root, workers=1, progress=False)
        for part, train in zip(mine, trains):
            if part not in parts:
                continue
            tables = load(root, train, coverage, seeds=list(SEEDS))
            for kind in ("episodes", "states", "greedy", "coverage", "embeddings"):
                frame = getattr(tables, kind)
                if frame is not None:
                    out[f"{part}/{kind}"] = _digest(frame)
    return out


def first_difference(expected: dict[str, str], got: dict[str, str]) -> str | None:
    """The first table (in `expected`'s order) whose digest differs or is missing, or None."""
    for name, digest in expected.items():
        if got.get(name) != digest:
            return name
    extra = sorted(set(got) - set(expected))
    return extra[0] if extra else None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m replication.tools.digests", description=__doc__)
    parser.add_argument("--write", action="store_true", help=f"rewrite {REFERENCE.name}")
    parser.add_argument("--only", action="append", choices=PARTS, help="compute only this part")
    args = parser.parse_args(argv)
    from replication.experiment.codepaths import machine

    digests = compute(tuple(args.only) if args.only else PARTS)
    if args.write:
        if args.only:
            parser.error("--write records every part: drop --only")
        from replication.experiment.provenance import write_json

        write_json(REFERENCE, {"machine": machine(), "digests": digests})
    print(json.dumps(digests, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
