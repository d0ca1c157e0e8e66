"""Command line: ``python -m replication run --env cartpole --method coverage --seeds 0-49``.

Every input is checked before any work: unknown envs, methods or fields, bad values and bad seed
ranges are refused with a message naming them (exit status 2).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path
from typing import Any, Iterator

from replication.envs.registry import envs
from replication.experiment.config import CoverageConfig, TrainConfig, apply_overrides, parse_seeds
from replication.methods import registered

__all__ = ["main"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m replication",
                                     description="coverage-drl experiment engine")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="train (or reuse) runs and compute their APC")
    run.add_argument("--env", required=True, choices=envs())
    run.add_argument("--method", required=True, choices=registered())
    run.add_argument("--seeds", required=True, help="e.g. 0-49, 3 or 0,2,5-7")
    run.add_argument("--episodes", type=int, default=None, help="episodes per seed (1000)")
    run.add_argument("--env-steps", type=int, default=None,
                     help="env-step budget per seed (default: none; mountaincar and acrobot: the zoo's)")
    run.add_argument("--k", type=int, default=None,
                     help="episodes per stored batch (100; mountaincar and acrobot batch by "
                          "k_steps=5000 env steps instead: --set k_steps=N)")
    run.add_argument("--out", type=Path, default=None, help="results store (default: data/runs)")
    run.add_argument("--workers", type=int, default=None,
                     help="processes (default: all cores; 1 runs in-process with an episode bar)")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="FIELD=VALUE",
                     help="override a TrainConfig field (dqn.FIELD for DQN fields); repeatable")
    run.add_argument("--coverage-set", dest="coverage_overrides", action="append", default=[],
                     metavar="FIELD=VALUE", help="override a CoverageConfig field; repeatable")
    run.add_argument("--no-coverage", action="store_true", help="skip the APC pass")
    run.add_argument("--chunk-size", type=int, default=None,
                     help="runs per lockstep chunk (default: split evenly over the workers)")
    run.add_argument("--reuse-stale", action="store_true",
                     help="reuse stored results made by other code (default: recompute them)")
    run.add_argument("--scheduler", metavar="ADDRESS", default=None,
                     help="run the chunks on the dask cluster at ADDRESS (e.g. tcp://host:8786); "
                          "its workers must run with the pinned code paths: start each as "
                          "`env $(python -m replication.experiment.codepaths) dask worker ADDRESS`")
    return parser


@contextlib.contextmanager
def _cluster(address: str | None) -> Iterator[tuple[Any, int | None]]:
    """(executor, worker threads) of the dask cluster at `address`, or (None, None) for the local
    pool. A worker whose code paths are not pinned (`replication.experiment.codepaths`) would
    compute other bytes than this machine, so the cluster is refused, naming the worker."""
    if address is None:
        yield None, None
        return
    from distributed import Client

    from replication.experiment.codepaths import pin

    with Client(address, timeout="20s") as client:
        unpinned = {worker: problems for worker, problems in client.run(pin).items() if problems}
        if unpinned:
            said = "; ".join(f"{w}: {'; '.join(p)}" for w, p in unpinned.items())
            raise SystemExit(f"refused: dask workers without the pinned code paths would compute "
                             f"other numbers ({said}). Start each worker as `env $(python -m "
                             f"replication.experiment.codepaths) dask worker {address}`.")
        yield client.get_executor(), sum(client.nthreads().values())


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
        base = {}
        if args.episodes is not None:
            base["episodes"] = args.episodes
        if args.k is not None:
            base["k"] = args.k
        if args.env_steps is not None:
            base["env_steps"] = args.env_steps
        config = apply_overrides(TrainConfig.default(args.env, args.method, **base),
                                 args.overrides)
        if args.k is not None and config.k_steps:
            raise ValueError(f"--k {args.k}: {args.env} stores its states every k_steps="
                             f"{config.k_steps} env steps, so k would be ignored; use --set "
                             "k_steps=N, or --set k_steps=0 to batch by --k episodes")
        coverage = None if args.no_coverage else apply_overrides(CoverageConfig(),
                                                                 args.coverage_overrides)
        for name in ("workers", "chunk_size"):
            value = getattr(args, name)
            if value is not None and value < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be positive, got {value}")
    except (ValueError, TypeError) as err:
        parser.error(str(err))
    from replication.experiment.engine import run_config

    with _cluster(args.scheduler) as (executor, threads):
        out = run_config(config, seeds, coverage=coverage, root=args.out, executor=executor,
                         workers=args.workers or threads, chunk_size=args.chunk_size,
                         reuse_stale=args.reuse_stale)
    print(f"results: {out}")
    if coverage is not None:
        print(f"coverage: {out / 'coverage' / coverage.hash}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
