"""Wall time of ``make verify`` per study: ``python benchmarks/verify.py [--sample 2]``.

Runs ``python -m replication.tools.verify --study NAME`` (the study's table rebuilt from its
committed evidence, then a sample of its seeds of every method retrained at the committed
settings from an empty store and compared bitwise) in a fresh process for every registered study
with committed results, as ``make verify STUDY=NAME`` does, and prints each one's wall time
against the 5-minute target, with what it printed.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

TARGET_S = 5 * 60
REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    from replication.experiment.provenance import run_header
    from replication.studies import studies, study_spec
    from replication.studies.evidence import folder

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample", type=int, default=2)
    args = parser.parse_args()
    print(run_header(f"python benchmarks/verify.py --sample {args.sample}"))
    rows = []
    for name in studies():
        if not (folder(REPO / "figures", study_spec(name)) / "per_seed.csv").exists():
            continue
        start = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "replication.tools.verify", "--study", name,
                               "--sample", str(args.sample)], cwd=REPO, capture_output=True,
                              text=True)
        wall = time.perf_counter() - start
        print("```\n" + done.stdout.strip() + "\n```\n")
        rows.append((name, done.returncode, wall))
    print(f"| study | exit status | wall time, {args.sample} seeds of every method, "
          f"{os.cpu_count()} cores | within {TARGET_S // 60} min |\n|---|---|---|---|")
    for name, code, wall in rows:
        print(f"| `{name}` | {code} | {wall:.0f} s = {wall / 60:.1f} min | "
              f"{'yes' if wall <= TARGET_S else 'no'} |")


if __name__ == "__main__":
    main()
