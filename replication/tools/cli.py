"""Command line: ``python -m replication run --env cartpole --method coverage --seeds 0-49``.

Every input is checked before any work: a usage error (an unknown flag, env or method) prints
the ``run`` usage; a bad value, a bad seed range or flags that contradict each other are refused
in one line naming the flag to change (exit status 2 either way). What stops a started run is
said in one line, without a traceback (exit status 1; 130 on Ctrl-C, which stops within seconds,
saying how many chunks it stopped), and every chunk already stored is kept: a rerun reuses it. A
run ends with what it did: runs trained and reused, per-seed summaries, where the results are
and the line of Python that loads them.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path
from typing import Any

from replication.envs.registry import envs
from replication.experiment.cluster import ClusterError, connect
from replication.experiment.config import (CoverageConfig, TrainConfig, apply_overrides,
                                         parse_seeds, seeds_text)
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


class _Failure(Exception):
    """A failure the user can act on: said in one line, exit status 1."""


def _conflicts(args: argparse.Namespace) -> None:
    """Refuse flags that say the same thing twice, or contradict each other."""
    fields = {item.split("=", 1)[0] for item in args.overrides}
    for flag, field in (("--episodes", "episodes"), ("--k", "k"), ("--env-steps", "env_steps")):
        if getattr(args, field) is not None and field in fields:
            raise ValueError(f"{flag} and --set {field}= both set {field}: give one")
    if args.no_coverage and args.coverage_overrides:
        raise ValueError("--no-coverage skips the APC pass, so --coverage-set "
                         f"{args.coverage_overrides[0]} would be ignored: drop one")


def _checked_out(out: Path | None) -> None:
    """Refuse a results folder that cannot be written, before any work (by writing to it: a
    permission check alone would pass for root on a read-only file system)."""
    if out is None:
        return
    if out.exists() and not out.is_dir():
        raise _Failure(f"--out {out} is a file, not a folder: give a folder for the results "
                       "store")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as err:
        raise _Failure(f"--out {out} cannot be written ({err.strerror or err}): choose a folder "
                       "you can write to") from None


def _config(args: argparse.Namespace) -> tuple[TrainConfig, CoverageConfig | None, list[int]]:
    seeds = parse_seeds(args.seeds)
    _conflicts(args)
    base = {k: v for k, v in (("episodes", args.episodes), ("k", args.k),
                              ("env_steps", args.env_steps)) if v is not None}
    config = apply_overrides(TrainConfig.default(args.env, args.method, **base), args.overrides)
    if args.k is not None and config.k_steps:
        raise ValueError(f"--k {args.k}: {args.env} stores its states every k_steps="
                         f"{config.k_steps} env steps, so k would be ignored; use --set "
                         "k_steps=N, or --set k_steps=0 to batch by --k episodes")
    if not config.k_steps and config.episodes and config.k > config.episodes:
        given = "" if args.k is not None else ", the default"
        raise ValueError(f"--k {config.k} (episodes per stored batch{given}) is more than the "
                         f"{config.episodes} episodes of a run (--episodes), so no batch would "
                         f"ever be stored: give --k {config.episodes} or less")
    coverage = None if args.no_coverage else apply_overrides(CoverageConfig(),
                                                             args.coverage_overrides)
    for name in ("workers", "chunk_size"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be positive, got {value}")
    return config, coverage, seeds


def _spread(values: Any) -> str:
    import numpy as np

    values = np.asarray(values, dtype=np.float64)
    return f"{values.mean():.3g} (sd {values.std(ddof=1):.2g})" if len(values) > 1 else \
        f"{values.mean():.3g}"


def _summary(config: TrainConfig, coverage: CoverageConfig | None, seeds: list[int],
             root: Path, out: Path, reused: int) -> str:
    """What the run did and where it went, for the end of the command."""
    from replication.experiment.measure import coverage_id
    from replication.experiment.results import load_folder
    from replication.experiment.store import RunStore

    folder = out if coverage is None else RunStore.of(root, config).coverage_dir(
        coverage_id(root, config, coverage, seeds))
    tables = load_folder(folder, seeds)
    episodes = tables.episodes.sort_values(["seed", "episode"], kind="stable")
    last = config.k if not config.k_steps else max(1, len(episodes) // (10 * len(seeds)))
    returns = episodes.groupby("seed")["return"].agg(lambda r: r.iloc[-last:].mean())
    lines = [f"{len(seeds) - reused} runs trained, {reused} reused from the store "
             f"({config.env} / {config.method}, seeds {seeds_text(seeds)})",
             f"mean return over each run's last {last} episodes: {_spread(returns)}"]
    if tables.coverage is not None:
        final = tables.coverage.sort_values(["seed", "episode"], kind="stable")
        for mode, rows in final.groupby("mode", sort=True):
            apc = 100 * rows.groupby("seed")["apc"].last()
            lines.append(f"APC after the last batch, {mode}: {_spread(apc)} %")
    lines.append(f"results (episodes, visited states, greedy evaluation, networks): {out}")
    if coverage is not None:
        lines.append(f"coverage (APC per batch, embeddings): {folder}")
    lines.append("load them: from replication.experiment.results import load_folder; "
                 f"tables = load_folder({str(folder)!r})")
    return "\n".join(lines)


def _reused(config: TrainConfig, seeds: list[int], root: Path, reuse_stale: bool) -> int:
    from replication.experiment.provenance import code_fingerprint
    from replication.experiment.store import RunStore

    done = RunStore.of(root, config).finished_seeds(code_fingerprint("training"), reuse_stale)
    return len(set(seeds) & done)


def _interrupted(stopped: int | None, kept: int, runs: int, root: Path) -> str:
    """What a Ctrl-C left, in one line: the chunks stopped, the runs stored and what a rerun
    does."""
    chunks = ("" if not stopped else
              f"stopped the {stopped} chunk{'s' if stopped > 1 else ''} in flight; ")
    if not kept:
        return f"interrupted: {chunks}no run was stored yet, so a rerun trains all {runs}"
    rest = (f" and trains the other {runs - kept}" if kept < runs else "")
    return (f"interrupted: {chunks}{kept} of {runs} runs are stored in {root}: a rerun reuses "
            f"them{rest}")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)  # a usage error: argparse prints the usage, exit status 2
    try:
        config, coverage, seeds = _config(args)
    except (ValueError, TypeError) as err:  # a bad value: one line naming it, no usage
        print(f"python -m replication run: error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    from replication.experiment.engine import run_config
    from replication.experiment.paths import store_root

    root = Path(args.out) if args.out is not None else store_root()
    try:
        _checked_out(args.out)
        reused = _reused(config, seeds, root, args.reuse_stale)
        with connect(args.scheduler) as (executor, threads):
            out = run_config(config, seeds, coverage=coverage, root=root, executor=executor,
                             workers=args.workers or threads, chunk_size=args.chunk_size,
                             reuse_stale=args.reuse_stale)
    except KeyboardInterrupt as err:
        print(_interrupted(getattr(err, "stopped", None),
                           _reused(config, seeds, root, args.reuse_stale), len(seeds), root),
              file=sys.stderr)
        return 130
    except (_Failure, ClusterError, PermissionError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    print(_summary(config, coverage, seeds, root, out, reused))
    return 0


if __name__ == "__main__":
    sys.exit(main())
