"""``make clean-results`` removes what runs wrote and git ignores, never a committed file."""

import shutil
import subprocess

import pytest

from replication.experiment.paths import REPO


@pytest.mark.skipif(shutil.which("git") is None or shutil.which("make") is None,
                    reason="needs git and make")
def test_clean_results_removes_the_stores_and_smoke_folders_and_no_committed_file(tmp_path):
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", "--depth", "1", f"file://{REPO}", str(clone)],
                   check=True)
    written = ["data/runs/cartpole/x.parquet", "data/quick/runs/y.parquet", "data/tiny/z.json",
               "data/executed/05_verdict.ipynb", "data/reproduce.json",
               "figures/quick/studies/cartpole/table.md"]
    for name in written:
        (clone / name).parent.mkdir(parents=True, exist_ok=True)
        (clone / name).write_text("written by a run")
    done = subprocess.run(["make", "-s", "-C", str(clone), "clean-results"], capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr
    assert not [name for name in written if (clone / name).exists()]
    status = subprocess.run(["git", "-C", str(clone), "status", "--porcelain"],
                            capture_output=True, text=True, check=True).stdout
    assert status == "", f"clean-results changed committed files:\n{status}"
    assert (clone / "figures/studies/cartpole/per_seed.csv").exists()
    assert (clone / "data/README.md").exists()
