"""The command line as a user meets it: contradictions refused with the ``run`` usage, failures
in one line with exit status 1 (130 on Ctrl-C) and no traceback, and a run that says what it did.
Failures run the CLI as a subprocess, as a user would."""

import os
import signal
import subprocess
import sys
import time
from dataclasses import replace

import pandas as pd
import pytest

from replication.experiment import engine
from replication.experiment.config import CoverageConfig, TrainConfig
from replication.experiment.paths import REPO
from replication.experiment.results import load, load_folder
from replication.tools.cli import main as cli

BASE = ["run", "--env", "cartpole", "--method", "baseline", "--seeds", "0-1"]
SMALL = ["--episodes", "8", "--k", "4", "--workers", "1", "--set", "dqn.learning_starts=50",
         "--set", "dqn.buffer_size=1000", "--coverage-set", "reference_states=200",
         "--coverage-set", "per_batch_fit_states=40"]


def _configs() -> tuple[TrainConfig, CoverageConfig]:
    """The configs `BASE` + `SMALL` run."""
    train = TrainConfig.default("cartpole", "baseline", episodes=8, k=4)
    dqn = replace(train.dqn, learning_starts=50, buffer_size=1000)
    return (replace(train, dqn=dqn), CoverageConfig(reference_states=200, per_batch_fit_states=40))


def _cli(*argv: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "replication", *argv], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("extra, message", [
    (["--episodes", "5", "--set", "episodes=6"], "--episodes and --set episodes= both set"),
    (["--k", "5", "--set", "k=6"], "--k and --set k= both set"),
    (["--no-coverage", "--coverage-set", "cell_size=1"], "--coverage-set cell_size=1 would be"),
    (["--episodes", "10", "--k", "20"], "k=20 episodes per batch is more than the 10 episodes"),
])
def test_contradicting_flags_are_refused_with_the_run_usage(extra, message, capsys, monkeypatch):
    monkeypatch.setattr(engine, "run_config", lambda *a, **k: pytest.fail("work started"))
    with pytest.raises(SystemExit) as exit_info:
        cli([*BASE, *extra])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and message in err
    assert "usage: python -m replication run" in err


def test_an_out_that_is_a_file_fails_in_one_line(tmp_path):
    (tmp_path / "file").write_text("x")
    done = _cli(*BASE, *SMALL, "--out", str(tmp_path / "file"))
    assert done.returncode == 1, done.stderr
    assert done.stderr.strip().splitlines() == [
        f"error: --out {tmp_path / 'file'} is a file, not a folder: give a folder for the "
        "results store"]


def test_an_out_that_cannot_be_written_fails_in_one_line():
    done = _cli(*BASE, *SMALL, "--out", "/proc/coverage-drl-store")
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr.startswith("error: --out /proc/coverage-drl-store cannot be written")


def test_an_unreachable_scheduler_fails_in_one_line_naming_it(tmp_path):
    start = time.perf_counter()
    done = _cli(*BASE, *SMALL, "--out", str(tmp_path), "--scheduler", "tcp://127.0.0.1:9")
    assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
    assert "cannot reach the dask scheduler at tcp://127.0.0.1:9 within 10 s" in done.stderr
    assert time.perf_counter() - start < 60


def test_ctrl_c_exits_130_and_keeps_what_was_stored(tmp_path):
    argv = [sys.executable, "-m", "replication", *BASE, "--episodes", "3000", "--k", "100",
            "--workers", "1", "--no-coverage", "--out", str(tmp_path)]
    # a shell's background job inherits SIGINT ignored; a user's terminal delivers it
    proc = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=lambda: signal.signal(signal.SIGINT,
                                                                        signal.SIG_DFL))
    deadline = time.time() + 60
    while not (tmp_path / "cartpole").exists() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted: 0 of 2 runs are stored" in err


def test_ctrl_c_on_a_pool_lets_the_chunks_in_flight_finish_and_keeps_them(tmp_path):
    argv = [sys.executable, "-m", "replication", "run", "--env", "cartpole", "--method",
            "baseline", "--seeds", "0-9", "--episodes", "120", "--k", "60", "--workers", "2",
            "--chunk-size", "1", "--no-coverage", "--out", str(tmp_path)]
    proc = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))

    def stored() -> int:
        return len(list(tmp_path.glob("cartpole/baseline/*/chunks/*.json")))

    deadline = time.time() + 120
    while not stored() and time.time() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the run and its workers
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "the chunks in flight finish and are kept" in err and "Traceback" not in err
    kept = stored()
    # the running chunks finished (and the few the pool had queued); those not started did not
    assert 1 < kept < 10
    assert (f"interrupted: {kept} of 10 runs are stored in {tmp_path} and a rerun reuses them; "
            "the chunks in flight finished first") in err


def test_a_run_ends_with_what_it_did_and_a_rerun_reuses_it(tmp_path, capsys):
    assert cli([*BASE, *SMALL, "--out", str(tmp_path)]) == 0
    first = capsys.readouterr().out
    assert "2 runs trained, 0 reused from the store" in first
    assert "mean return over each run's last 4 episodes:" in first
    assert "APC after the last batch, per-batch:" in first and "reference:" in first
    assert f"results (episodes, visited states, greedy evaluation, networks): {tmp_path}" in first
    said = next(line for line in first.splitlines() if line.startswith("load them: "))
    scope: dict = {}
    exec(said.removeprefix("load them: "), scope)  # the printed line, run as a user pastes it
    expected = load(tmp_path, *_configs(), [0, 1])
    for kind in ("episodes", "states", "coverage", "embeddings"):
        pd.testing.assert_frame_equal(getattr(scope["tables"], kind), getattr(expected, kind))
    run_folder = next(line.split(": ", 1)[1] for line in first.splitlines()
                  if line.startswith("results ("))
    alone = load_folder(run_folder)  # a run's own folder: its training tables, no APC pass
    assert alone.coverage is None and alone.episodes.equals(expected.episodes)
    with pytest.raises(FileNotFoundError, match="not a stored run's folder"):
        load_folder(tmp_path)
    assert cli([*BASE, *SMALL, "--out", str(tmp_path)]) == 0
    assert "0 runs trained, 2 reused from the store" in capsys.readouterr().out
    assert os.listdir(tmp_path) == ["cartpole"]


@pytest.mark.parametrize("argv, message", [
    (["run", "--env", "pong", "--method", "coverage", "--seeds", "0"], "invalid choice: 'pong'"),
    (["run", "--env", "cartpole", "--method", "rrt", "--seeds", "0"], "invalid choice: 'rrt'"),
    (["run", "--env", "cartpole", "--method", "coverage", "--seeds", "9-2"], "bad seed range"),
    (["run", "--env", "cartpole", "--method", "coverage", "--seeds", "0", "--set", "nope=1"],
     "unknown field 'nope'"),
    (["run", "--env", "cartpole", "--method", "coverage", "--seeds", "0", "--episodes", "0"],
     "episodes must be positive"),
    (["run", "--env", "cartpole", "--method", "coverage", "--seeds", "0", "--coverage-set",
      "modes=paper"], "modes must be"),
    (["run", "--env", "mountaincar", "--method", "coverage", "--seeds", "0", "--k", "20"],
     "k would be ignored"),
])
def test_cli_refuses_bad_input_before_work(argv, message, capsys, monkeypatch):
    monkeypatch.setattr(engine, "run_config", lambda *a, **k: pytest.fail("work started"))
    with pytest.raises(SystemExit) as exit_info:
        cli(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_cli_runs_and_prints_where_results_went(tmp_path, capsys):
    code = cli(["run", "--env", "cartpole", "--method", "baseline", "--seeds", "0-1",
                "--episodes", "8", "--k", "4", "--out", str(tmp_path), "--workers", "1",
                "--set", "dqn.learning_starts=50", "--set", "dqn.buffer_size=1000",
                "--coverage-set", "reference_states=200", "--coverage-set",
                "per_batch_fit_states=40"])
    out = capsys.readouterr().out
    assert code == 0 and f"networks): {tmp_path}" in out
    assert (tmp_path / "cartpole" / "baseline").exists()
