"""Wall time of the commands a user runs first: ``python benchmarks/commands.py [--only NAME ...]``.

Each command runs in a fresh process from this checkout, as ``make`` runs it (the pinned
variables come from the environment ``make benchmarks`` exports):

- ``env``: ``make env``'s install into a fresh virtual environment in a temporary folder (pip's
  cache as this machine has it: a first install also downloads about 1 GB);
- ``quick``: ``make reproduce QUICK=1`` on an empty store (``reproduce --quick --into`` a
  temporary folder, so nothing stored earlier is reused and ``data/quick`` is left alone);
- ``test``: ``make test``'s two halves, the pytest suite and nbval at smoke scale;
- ``verify``: ``make verify`` at its default (every study: 2 seeds of every method retrained).

Prints one markdown table (command, exit status, wall time, the load average when it started,
so a run on a busy machine shows as such), with the commit, the date and the cores. The README's
command table includes it; `make reproduce`'s paper-scale time is its own record
(``figures/reproduce_times.md``).
"""

from __future__ import annotations

import argparse
import datetime
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PY = sys.executable


def _commands(scratch: Path) -> dict[str, tuple[str, list[tuple[list[str], dict]]]]:
    """name -> (what the user types, the processes it runs in order, each with the environment
    it adds)."""
    nbval = [PY, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--nbval-lax",
             "--nbval-cell-timeout=600", "notebooks/"]
    venv = scratch / "venv"
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet",
           "--disable-pip-version-check"]
    return {
        "env": ("make env", [(["python3.11", "-m", "venv", str(venv)], {}),
                             ([*pip, "-r", "environment.txt"], {}),
                             ([*pip, "--no-deps", "--no-build-isolation", "-e", "."], {})]),
        "quick": ("make reproduce QUICK=1", [([PY, "-m", "replication.tools.reproduce", "--quick",
                                               "--into", str(scratch / "quick")], {})]),
        "test": ("make test", [([PY, "-m", "pytest", "-q"], {}),
                               (nbval, {"COVERAGE_DRL_QUICK": "1"})]),
        "verify": ("make verify", [([PY, "-m", "replication.tools.verify"], {})]),
    }


def _timed(processes: list[tuple[list[str], dict]]) -> tuple[int, float, float]:
    """Exit status (the first non-zero), wall seconds, and the 1-minute load average at the start."""
    load, start, status = os.getloadavg()[0], time.perf_counter(), 0
    for argv, env in processes:
        # what the command prints goes to stderr: the terminal sees it, the result file does not
        done = subprocess.run(argv, cwd=REPO, env={**os.environ, **env}, stdout=sys.stderr)
        status = status or done.returncode
    return status, time.perf_counter() - start, load


def _commit() -> str:
    from replication.experiment.provenance import git_commit

    return git_commit()[:12]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", choices=("env", "quick", "test", "verify"),
                        default=["env", "quick", "test", "verify"])
    parser.add_argument("--line", metavar="FILE",
                        help="also write the times as one sentence to FILE (the README's quick "
                             "start pastes it)")
    args = parser.parse_args()
    rows, said = [], []
    with tempfile.TemporaryDirectory() as scratch:
        commands = _commands(Path(scratch))
        for name in args.only:
            typed, processes = commands[name]
            print(f"[commands] {typed} ...", file=sys.stderr, flush=True)
            status, wall, load = _timed(processes)
            rows.append(f"| `{typed}` | {status} | {wall / 60:.1f} min ({wall:.0f} s) | {load:.2f} |")
            said.append(f"`{typed}` {wall / 60:.1f} min" + ("" if status == 0 else
                                                            f" (exit status {status})"))
    print("| command | exit status | wall time | load average at its start |")
    print("|---|---|---|---|")
    print("\n".join(rows))
    print(f"\nMeasured by `python benchmarks/commands.py` at `{_commit()}`, "
          f"{datetime.date.today().isoformat()}, {os.cpu_count()} cores, one command at a time "
          "(`make reproduce QUICK=1` on an empty store).")
    if args.line:
        Path(args.line).write_text(
            f"Measured on this project's {os.cpu_count()}-core machine at `{_commit()}` "
            f"({datetime.date.today().isoformat()}, one command at a time): " + ", ".join(said)
            + " ([`benchmarks/commands_result.md`](benchmarks/commands_result.md)).\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
