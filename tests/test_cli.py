"""The command line as a user meets it: a usage error with the ``run`` usage, a bad value or a
contradiction in one line naming the flag, failures in one line with exit status 1 (130 on
Ctrl-C, which stops within seconds) and no traceback, and a run that says what it did. Failures
run the CLI as a subprocess, as a user would."""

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
    (["--episodes", "10", "--k", "20"], "--k 20 (episodes per stored batch) is more than the 10 "
                                        "episodes of a run (--episodes), so no batch would ever "
                                        "be stored: give --k 10 or less"),
    (["--episodes", "5"], "--k 100 (episodes per stored batch, the default) is more than the 5"),
])
def test_contradicting_flags_are_refused_in_one_line_naming_the_flag(extra, message, capsys,
                                                                    monkeypatch):
    monkeypatch.setattr(engine, "run_config", lambda *a, **k: pytest.fail("work started"))
    with pytest.raises(SystemExit) as exit_info:
        cli([*BASE, *extra])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and message in err
    assert "usage:" not in err and err.count("\n") == 1
    assert err.startswith("python -m replication run: error: ")


def test_a_usage_error_prints_the_usage(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli([*BASE, "--no-such-flag"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "usage: python -m replication" in err
    assert "unrecognized arguments: --no-such-flag" in err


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
    assert "Traceback" not in err
    assert "interrupted: no run was stored yet, so a rerun trains all 2" in err


def _pool_run(tmp_path):
    argv = [sys.executable, "-m", "replication", "run", "--env", "cartpole", "--method",
            "baseline", "--seeds", "0-9", "--episodes", "120", "--k", "60", "--workers", "2",
            "--chunk-size", "1", "--no-coverage", "--out", str(tmp_path)]
    return subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _stored(tmp_path) -> int:
    return len(list(tmp_path.glob("cartpole/baseline/*/chunks/*.json")))


def _after_the_first_chunk(tmp_path) -> None:
    deadline = time.time() + 120
    while not _stored(tmp_path) and time.time() < deadline:
        time.sleep(0.05)


def test_a_local_pools_workers_ignore_ctrl_c_from_their_start_and_this_process_keeps_it():
    """Ctrl-C is blocked in a worker before its initializer has run (while it imports), then
    ignored; this process's own mask is as before the pool started."""
    from concurrent.futures import ProcessPoolExecutor

    from replication.experiment.engine import WORKERS, _ignore_interrupt

    mask = signal.SIG_BLOCK, []  # pthread_sigmask(SIG_BLOCK, []) reads the mask
    with ProcessPoolExecutor(1, mp_context=WORKERS) as bare:  # no initializer runs in it
        assert signal.SIGINT in bare.submit(signal.pthread_sigmask, *mask).result()
    with ProcessPoolExecutor(1, mp_context=WORKERS, initializer=_ignore_interrupt) as pool:
        assert pool.submit(signal.getsignal, signal.SIGINT).result() == signal.SIG_IGN
        assert signal.SIGINT not in pool.submit(signal.pthread_sigmask, *mask).result()
    assert signal.SIGINT not in signal.pthread_sigmask(*mask)


def test_ctrl_c_on_a_pool_stops_within_seconds_says_what_it_stopped_and_keeps_the_rest(tmp_path):
    proc = _pool_run(tmp_path)
    _after_the_first_chunk(tmp_path)
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the run and its workers
    pressed = time.time()
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert time.time() - pressed < 10, "Ctrl-C took more than a few seconds to stop the run"
    assert "Traceback" not in err and "Exception ignored" not in err
    kept = _stored(tmp_path)
    assert 1 <= kept < 10
    assert "interrupted: stopped the 2 chunks in flight; " in err
    assert (f"{kept} of 10 runs are stored in {tmp_path}: a rerun reuses them and trains the "
            f"other {10 - kept}") in err


def test_two_ctrl_c_at_the_run_alone_print_no_traceback(tmp_path):
    proc = _pool_run(tmp_path)
    _after_the_first_chunk(tmp_path)
    proc.send_signal(signal.SIGINT)  # to the parent only, twice, as `kill -INT` would
    time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "Exception ignored" not in err and "Errno" not in err
    assert "interrupted: " in err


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
