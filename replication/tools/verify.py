"""``make verify``: every registered study checked on the reader's machine, each in minutes.

For each study (``--study NAME`` for one):

1. Its table and sentences rebuilt from its committed per-seed evidence (`replication.studies.
   publish.rebuild`), each compared with the committed file.
2. A sample of its seeds (every method on each) retrained and remeasured from an empty store at
   the committed study's settings, every per-seed value compared with the committed one,
   bitwise. A seed's values do not depend on the seeds trained beside it, so a sample
   reproduces the study's own numbers for those seeds; an endpoint that pools every seed's
   states (a balanced map) cannot be checked from a sample, and its inputs, each seed's training,
   are checked through the seed's other endpoints.
3. Where a value differs (another CPU's numerics), it says so, names the first value with both
   machines' records, and tests per endpoint whether the sample's values could come from the
   committed per-seed distribution (Mann-Whitney U, two-sided). ``--full`` reruns the whole
   study and compares every row: same verdict labels, each estimate inside the committed interval.

Exit status 0 only when everything checked is identical (with ``--full``: every row agrees).

    python -m replication.tools.verify [--study NAME] [--seeds 100,101 | --sample 2] [--draw 0]
                                       [--full]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from replication.experiment.codepaths import machine
from replication.experiment.paths import REPO, store_root
from replication.seeding import rng
from replication.studies import evidence as files
from replication.studies import studies, study_spec
from replication.studies.publish import ROWS, rebuild
from replication.studies.run import per_seed, run
from replication.studies.spec import Evidence, Study

__all__ = ["main", "choose_seeds", "sample_endpoints", "compare", "verify_study"]

FIGURES = REPO / "figures"


def choose_seeds(study_seeds: tuple[int, ...], sample: int, draw: int) -> list[int]:
    """`sample` of the study's seeds, drawn without replacement from the stream
    ``(draw, "verify/seeds")``, in increasing order."""
    if not 1 <= sample <= len(study_seeds):
        raise ValueError(f"--sample {sample} is out of range: 1 to {len(study_seeds)}")
    chosen = rng(draw, "verify/seeds").choice(len(study_seeds), size=sample, replace=False)
    return sorted(int(study_seeds[i]) for i in chosen)


def sample_endpoints(evidence: Evidence, seeds: list[int], root: Path,
                     workers: int | None = None) -> dict[str, pd.DataFrame]:
    """method -> the per-seed values of `seeds` that a sample can give, trained and measured into
    `root` at the committed settings by the study's own path."""
    measured = run(evidence.study, evidence.settings, root, workers, progress=False, seeds=seeds)
    return per_seed(measured, pooled=False)


def compare(committed: dict[str, pd.DataFrame],
            measured: dict[str, pd.DataFrame]) -> list[tuple[str, int, str, float, float]]:
    """Every (method, seed, column, committed, measured) whose values differ in any bit."""
    out = []
    for method, frame in measured.items():
        for seed in frame.index:
            for column in frame.columns:
                a, b = committed[method].loc[seed, column], frame.loc[seed, column]
                same = (np.float64(a).tobytes() == np.float64(b).tobytes()
                        or (np.isnan(a) and np.isnan(b)))
                if not same:
                    out.append((method, int(seed), column, float(a), float(b)))
    return out


def _agreement(committed: dict[str, pd.DataFrame], measured: dict[str, pd.DataFrame]) -> None:
    """Per method and endpoint, a Mann-Whitney U test of the sample against the committed seeds."""
    from scipy.stats import mannwhitneyu

    print("   Could the sample come from the committed per-seed distribution? "
          "(Mann-Whitney U, two-sided; a small p says no)")
    for method, frame in measured.items():
        for column in frame.columns:
            p = mannwhitneyu(frame[column], committed[method][column]).pvalue
            print(f"     {method:9s} {column:18s} p = {p:.3f}")


def _rebuilt(study: Study, figures: Path) -> tuple[Evidence, bool]:
    """The study's evidence, and whether every text rebuilt from it equals the committed one."""
    done = rebuild(figures, study)
    where = files.folder(figures, study)
    same = {name: (where / f"{name}.md").exists() and (where / f"{name}.md").read_text() == text
            for name, text in done.texts.items()}
    print(f"1. Rebuilt from the committed evidence: " + ", ".join(
        f"{name}.md {'identical' if ok else 'DIFFERS'}" for name, ok in same.items()))
    return done.evidence, all(same.values())


def _full(evidence: Evidence, figures: Path) -> bool:
    """Rerun the whole study (into data/runs) and compare every row with the committed one."""
    from replication.studies.publish import report
    from replication.studies.spec import Evidence as Fresh

    study = evidence.study
    committed = json.loads((files.folder(figures, study) / f"{ROWS}.json").read_text())["rows"]
    measured = run(study, evidence.settings, store_root(REPO / "data"))
    values = per_seed(measured)
    frames = {f.name: f.read(f.frame(measured, values), evidence.settings)
              for f in study.evidence if f.read is not None}
    fresh = report(Fresh(study, evidence.settings, values, frames, evidence.provenance))
    ok = True
    for old, new in zip(committed, fresh.rows):
        same = (old["sign"], old["magnitude"]) == (new.sign, new.magnitude)
        inside = old["low"] <= new.estimate <= old["high"]
        ok &= same and inside
        print(f"   {new.name}, {new.method} vs {new.control}: {new.estimate:+.1f} % "
              f"({'same verdict' if same else 'verdict differs'}, "
              f"{'inside' if inside else 'outside'} the committed [{old['low']:+.1f}, "
              f"{old['high']:+.1f}])")
    return ok


def _length(settings: object) -> str:
    """How long each retrained run is: its episodes, or its env-step budget."""
    steps = getattr(settings, "env_steps", None)
    return f"{steps} env steps" if steps else f"{settings.episodes} episodes"


def _pooled(keys: list[str]) -> str:
    """What the sample cannot check, and how it is checked instead."""
    if not keys:
        return ""
    one = len(keys) == 1
    return (f"; {', '.join(keys)} {'pools' if one else 'pool'} every seed and {'is' if one else 'are'}"
            " checked through each seed's other endpoints")


def verify_study(study: Study, figures: Path, seeds: list[int] | None, sample: int, draw: int,
                 full: bool, workers: int | None) -> bool:
    """Steps 1-3 for one study; whether everything checked is identical."""
    start = time.perf_counter()
    print(f"== {study.name}: {study.question}")
    if not (files.folder(figures, study) / f"{files.PER_SEED}.csv").exists():
        print(f"   {study.name}: no committed results yet (run notebooks/{study.notebook}.ipynb); "
              "nothing to check")
        return True
    evidence, rebuilt = _rebuilt(study, figures)
    chosen = seeds or choose_seeds(evidence.settings.seeds, sample, draw)
    pooled = [e.key for e in study.endpoints if e.pooled]
    print(f"2. Retraining seeds {chosen} of every method from an empty store "
          f"({_length(evidence.settings)} each{_pooled(pooled)})")
    with tempfile.TemporaryDirectory(prefix="verify-") as root:
        measured = sample_endpoints(evidence, chosen, Path(root), workers)
    differs = compare(evidence.per_seed, measured)
    checked = sum(f.size for f in measured.values())
    if not differs:
        print(f"   identical on this machine: {checked} per-seed values, every bit")
    else:
        method, seed, column, old, new = differs[0]
        print(f"   not bitwise: another CPU's numerics. {len(differs)} of {checked} values "
              f"differ; the first: {method} seed {seed} {column}: committed {old!r}, here "
              f"{new!r}\n   committed on: {evidence.provenance.get('machine')}\n   this "
              f"machine: {machine()}")
        _agreement(evidence.per_seed, measured)
    ok = rebuilt and not differs
    if full:
        print("3. The whole study, rerun:")
        ok = _full(evidence, figures) and rebuilt
    print(f"   {study.name}: {'identical' if ok else 'NOT identical'} "
          f"({time.perf_counter() - start:.0f} s)")
    return ok


def _parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m replication.tools.verify",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--study", choices=studies(), help="one study (default: every one)")
    parser.add_argument("--seeds", help="comma-separated seeds of --study to retrain "
                        "(default: --sample of them, drawn with --draw)")
    parser.add_argument("--sample", type=int, default=2, help="seeds to draw (default 2)")
    parser.add_argument("--draw", type=int, default=0, help="seed of the draw (default 0)")
    parser.add_argument("--full", action="store_true", help="rerun the whole study too")
    parser.add_argument("--workers", type=int, default=None, help="training processes")
    parser.add_argument("--figures", type=Path, default=FIGURES, help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def _seeds(args: argparse.Namespace) -> list[int] | None:
    if args.seeds is None:
        return None
    if args.study is None:
        raise SystemExit("verify: --seeds needs --study NAME (seeds belong to one study)")
    try:
        seeds = sorted({int(s) for s in args.seeds.split(",")})
    except ValueError:
        raise SystemExit(f"verify: --seeds {args.seeds!r} is not a comma-separated list of "
                         "integers") from None
    study = study_spec(args.study)
    committed = files.read(args.figures, study).settings.seeds
    outside = [s for s in seeds if s not in committed]
    if outside:
        raise SystemExit(f"verify: --seeds {outside} are not seeds of the committed study "
                         f"{args.study!r} ({study.seeds_text(files.read(args.figures, study).settings)})")
    return seeds


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    if args.sample < 1:
        raise SystemExit(f"verify: --sample {args.sample} must be at least 1 (seeds retrained "
                         "per method)")
    seeds = _seeds(args)
    names = [args.study] if args.study else list(studies())
    results = {name: verify_study(study_spec(name), args.figures, seeds, args.sample, args.draw,
                                  args.full, args.workers) for name in names}
    print("\n" + "; ".join(f"{n}: {'identical' if ok else 'NOT identical'}"
                           for n, ok in results.items()))
    return 0 if all(results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
