"""``make verify``: the verdict checked on the reader's machine in minutes.

1. Rebuilds the verdict table from the committed per-seed evidence (`replication.analysis.evidence`)
   and says whether it equals the committed ``figures/verdict.md``.
2. Retrains and remeasures a sample of the confirmatory seeds (every method on each) from an
   empty store, at the committed study's settings, and compares every per-seed value they give
   with the committed one, bitwise. A seed's values do not depend on the seeds trained beside it,
   so a sample reproduces the study's own numbers for those seeds.
   The balanced-map endpoint pools every seed's states and so cannot be checked from a sample;
   its inputs, each seed's training, are checked through the seed's other endpoints.
3. Where a value differs (another CPU's numerics), says so, names the first value with both
   machines' records, and tests per endpoint whether the sample's values could come from the
   committed per-seed distribution (Mann-Whitney U, two-sided). ``--full`` reruns the whole study
   and compares every row: same verdict labels, each estimate inside the committed interval.

Exit status 0 only when everything checked is identical (with ``--full``: every row agrees).

    python -m replication.tools.verify [--seeds 100,101 | --sample 2] [--draw 0] [--full]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from replication.experiment.paths import REPO

__all__ = ["main", "choose_seeds", "sample_endpoints", "compare"]

FIGURES = REPO / "figures"


def choose_seeds(protocol_seeds: tuple[int, ...], sample: int, draw: int) -> list[int]:
    """`sample` of the protocol's seeds, drawn without replacement from the stream
    ``(draw, "verify/seeds")``, in increasing order."""
    from replication.seeding import rng

    if not 1 <= sample <= len(protocol_seeds):
        raise ValueError(f"--sample {sample} is out of range: 1 to {len(protocol_seeds)}")
    chosen = rng(draw, "verify/seeds").choice(len(protocol_seeds), size=sample, replace=False)
    return sorted(int(protocol_seeds[i]) for i in chosen)


def sample_endpoints(protocol, seeds: list[int], root: Path,
                     workers: int | None = None) -> dict[str, pd.DataFrame]:
    """method -> the per-seed endpoints of `seeds`, trained and measured into `root` as
    `replication.experiment.confirmatory.run_study` does, without the balanced maps."""
    from replication.analysis import verdict
    from replication.experiment.confirmatory import lattice_standardization, lattice_table
    from replication.experiment.engine import load, run_sweep
    from replication.protocol import METHODS

    configs = {m: protocol.train_config(m) for m in METHODS}
    per_batch = protocol.per_batch()
    run_sweep(configs.values(), seeds, coverage=per_batch, root=root, workers=workers)
    runs = {m: load(root, c, per_batch, seeds) for m, c in configs.items()}
    center, scale = lattice_standardization(protocol)
    lattice = {m: lattice_table(t.states, center, scale, protocol.lattice_cells)
               for m, t in runs.items()}
    return verdict.seed_endpoints(runs, lattice, protocol)


def compare(committed: dict[str, pd.DataFrame],
            measured: dict[str, pd.DataFrame]) -> list[tuple[str, int, str, float, float]]:
    """Every (method, seed, endpoint, committed, measured) whose values differ in any bit."""
    from replication.analysis.evidence import evidence_columns

    out = []
    for method, frame in measured.items():
        for seed in frame.index:
            for column in evidence_columns():
                a, b = committed[method].loc[seed, column], frame.loc[seed, column]
                same = (np.float64(a).tobytes() == np.float64(b).tobytes()
                        or (np.isnan(a) and np.isnan(b)))
                if not same:
                    out.append((method, int(seed), column, float(a), float(b)))
    return out


def _agreement(committed: dict[str, pd.DataFrame], measured: dict[str, pd.DataFrame]) -> None:
    """Per method and endpoint, a Mann-Whitney U test of the sample against the committed seeds."""
    from scipy.stats import mannwhitneyu

    from replication.analysis.evidence import per_seed_columns

    print("Could the sample come from the committed per-seed distribution? "
          "(Mann-Whitney U, two-sided; a small p says no)")
    for method, frame in measured.items():
        for column in per_seed_columns():
            p = mannwhitneyu(frame[column], committed[method][column]).pvalue
            print(f"  {method:9s} {column:18s} p = {p:.3f}")


def _full(evidence, figures: Path) -> bool:
    """Rerun the whole study (into data/runs), and compare every row with the committed one."""
    from replication.analysis import verdict
    from replication.experiment.confirmatory import run_study
    from replication.experiment.paths import store_root

    committed = json.loads((figures / "verdict_rows.json").read_text())["rows"]
    study = run_study(evidence.protocol, store_root(REPO / "data"))
    rows = verdict.verdict_rows(verdict.seed_endpoints(study.runs, study.lattice, study.protocol),
                                study.balanced, study.protocol)
    ok = True
    for old, new in zip(committed, rows):
        same = (old["sign"], old["magnitude"]) == (new.sign, new.magnitude)
        inside = old["low"] <= new.estimate <= old["high"]
        ok &= same and inside
        print(f"  {new.name}, {new.method} vs {new.control}: {new.estimate:+.1f} % "
              f"({'same verdict' if same else 'verdict differs'}, "
              f"{'inside' if inside else 'outside'} the committed [{old['low']:+.1f}, "
              f"{old['high']:+.1f}])")
    return ok


def _parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m replication.tools.verify",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", help="comma-separated confirmatory seeds to retrain "
                        "(default: --sample of them, drawn with --draw)")
    parser.add_argument("--sample", type=int, default=2, help="seeds to draw (default 2)")
    parser.add_argument("--draw", type=int, default=0, help="seed of the draw (default 0)")
    parser.add_argument("--full", action="store_true", help="rerun the whole study too")
    parser.add_argument("--workers", type=int, default=None, help="training processes")
    parser.add_argument("--figures", type=Path, default=FIGURES, help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def _seeds(args: argparse.Namespace, protocol) -> list[int]:
    if args.seeds is None:
        return choose_seeds(protocol.seeds, args.sample, args.draw)
    try:
        seeds = sorted({int(s) for s in args.seeds.split(",")})
    except ValueError:
        raise SystemExit(f"verify: --seeds {args.seeds!r} is not a comma-separated list of "
                         "integers") from None
    outside = [s for s in seeds if s not in protocol.seeds]
    if outside:
        raise SystemExit(f"verify: --seeds {outside} are not seeds of the committed study "
                         f"({protocol.seeds[0]}-{protocol.seeds[-1]})")
    return seeds


def main(argv: list[str] | None = None) -> int:
    from replication.analysis import evidence
    from replication.experiment.codepaths import machine

    args = _parse(argv)
    ev = evidence.read(args.figures)
    seeds = _seeds(args, ev.protocol)
    table, _ = evidence.rebuild(args.figures)
    rebuilt = table == (args.figures / "verdict.md").read_text()
    print(f"1. The verdict table rebuilt from the committed evidence: "
          f"{'identical to' if rebuilt else 'DIFFERS from'} figures/verdict.md")
    print(f"2. Retraining seeds {seeds} of every method from an empty store "
          f"({ev.protocol.episodes} episodes each; the balanced-map endpoint pools every seed "
          "and is checked through each seed's other endpoints)")
    with tempfile.TemporaryDirectory(prefix="verify-") as root:
        measured = sample_endpoints(ev.protocol, seeds, Path(root), args.workers)
    differs = compare(ev.per_seed, measured)
    checked = sum(f.size for f in measured.values())
    if not differs:
        print(f"   identical on this machine: {checked} per-seed values, every bit")
    else:
        method, seed, column, old, new = differs[0]
        print(f"   not bitwise: another CPU's numerics. {len(differs)} of {checked} values "
              f"differ; the first: {method} seed {seed} {column}: committed {old!r}, here "
              f"{new!r}\n   committed on: {ev.provenance.get('machine')}\n   this machine: "
              f"{machine()}")
        _agreement(ev.per_seed, measured)
    ok = rebuilt and not differs
    if args.full:
        print("3. The whole study, rerun:")
        ok = _full(ev, args.figures) and rebuilt
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
