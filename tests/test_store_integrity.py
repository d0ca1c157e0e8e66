"""The store never reuses what other code made, never merges a chunk twice, and survives kills."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from replication.experiment.paths import REPO

ARGS = ["--env", "cartpole", "--method", "uniform", "--episodes", "40", "--k", "10",
        "--no-coverage", "--workers", "1", "--chunk-size", "1",
        "--set", "states_per_batch=100", "--set", "dqn.hidden=16,16",
        "--set", "dqn.learning_starts=50", "--set", "dqn.buffer_size=1000",
        "--set", "dqn.exploration_steps=300", "--set", "dqn.target_update_interval=50"]


def cli(package_parent: Path, out: Path, seeds: str, **popen) -> list[str]:
    return [sys.executable, "-c",
            f"import sys; sys.path.insert(0, {str(package_parent)!r}); "
            "from replication.tools.cli import main; sys.exit(main())",
            "run", "--seeds", seeds, "--out", str(out), *ARGS]


def run_dir(out: Path) -> Path:
    (found,) = (out / "cartpole" / "uniform").iterdir()
    return found


def manifests(out: Path) -> dict[str, dict]:
    return {p.name: json.loads(p.read_text()) for p in (run_dir(out) / "chunks").glob("*.json")}


def test_changed_code_is_never_reused(tmp_path):
    copy = tmp_path / "repo"
    shutil.copytree(REPO / "replication", copy / "replication",
                    ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path / "runs"
    subprocess.run(cli(copy, out, "0"), check=True, capture_output=True, cwd=tmp_path)
    before = manifests(out)
    # rerun, same code: reused
    again = subprocess.run(cli(copy, out, "0"), check=True, capture_output=True, text=True,
                           cwd=tmp_path)
    assert manifests(out) == before and "other code" not in again.stderr
    # a result-producing module changes: the chunk is recomputed, and the warning says how to
    # accept the old one instead
    with open(copy / "replication" / "dqn.py", "a") as f:
        f.write("\n# an edit\n")
    changed = subprocess.run(cli(copy, out, "0"), check=True, capture_output=True, text=True,
                             cwd=tmp_path)
    assert "made by other code" in changed.stderr and "reuse_stale=True" in changed.stderr
    after = manifests(out)
    assert after.keys() == before.keys()
    (name,) = after
    assert after[name]["code"] != before[name]["code"]


def _kill(proc) -> bool:
    """SIGKILL the process group; True if the process was still running."""
    alive = proc.poll() is None
    if alive:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    return alive


def test_killed_sweeps_resume_without_duplicates_and_match_an_uninterrupted_run(tmp_path):
    seeds = "0-9"
    whole = tmp_path / "whole"
    subprocess.run(cli(REPO, whole, seeds), check=True, capture_output=True)
    out = tmp_path / "killed"
    rng = np.random.default_rng(0)
    kills, during_write = 0, 0
    for attempt in range(20):
        proc = subprocess.Popen(cli(REPO, out, seeds), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)
        writing = False
        if attempt % 2:  # kill the moment a temporary file (a write in progress) appears
            deadline = time.monotonic() + 30
            while proc.poll() is None and time.monotonic() < deadline and not writing:
                writing = out.exists() and any(out.rglob("*.tmp"))
        else:
            time.sleep(rng.uniform(1.5, 4.0))
        if _kill(proc):
            kills += 1
            during_write += writing
        for stale in out.rglob("*.tmp"):  # what a kill leaves behind is only ever ignored
            assert stale.name.startswith(".")
        if kills >= 5 and during_write >= 1:
            break
    assert kills >= 5 and during_write >= 1, (kills, during_write)
    subprocess.run(cli(REPO, out, seeds), check=True, capture_output=True)
    merged = pd.read_parquet(run_dir(out) / "episodes.parquet")
    assert not merged.duplicated(["seed", "episode"]).any()
    assert sorted(merged["seed"].unique()) == list(range(10))
    for name in ("episodes.parquet", "states.parquet"):
        assert (run_dir(out) / name).read_bytes() == (run_dir(whole) / name).read_bytes(), name
