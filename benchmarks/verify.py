"""Wall time of ``make verify`` at its default: ``python benchmarks/verify.py [--sample 2]``.

Runs ``python -m replication.tools.verify`` (the verdict table rebuilt from the committed
evidence, then a sample of confirmatory seeds of every method retrained at the committed study's
settings from an empty store and compared bitwise) in a fresh process, as ``make verify`` does,
and prints its wall time against the 5-minute target of the verification issue, with what it
printed.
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
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample", type=int, default=2)
    args = parser.parse_args()
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "replication.tools.verify", "--sample",
                           str(args.sample)], cwd=REPO, capture_output=True, text=True)
    wall = time.perf_counter() - start
    print("```\n" + done.stdout.strip() + "\n```\n")
    met = "met" if wall <= TARGET_S else "missed"
    print(f"make verify, {args.sample} seeds of every method, {os.cpu_count()} cores, exit status "
          f"{done.returncode}: {wall:.0f} s = {wall / 60:.1f} min (target {TARGET_S // 60} min: "
          f"{met})")


if __name__ == "__main__":
    main()
