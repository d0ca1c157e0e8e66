"""Same seed, same numbers: stored results are byte-identical whatever the workers, the chunking,
the executor or the other methods of a sweep (300 episodes, long enough for DQN to amplify any
rounding difference into different episodes: a one-ulp difference in one bias appeared after 54
updates with torch's fused Adam)."""

import subprocess
import sys
from pathlib import Path

import pytest

import replication.experiment.engine as engine
from replication.experiment.config import TrainConfig
from replication.dqn import DQNConfig

EPISODES = 300
DQN = DQNConfig(hidden=(32, 32), learning_starts=100, exploration_steps=1_000, buffer_size=5_000,
                target_update_interval=100)
SEEDS = [0, 1, 2, 3]
METHODS = ("baseline", "coverage", "uniform")


def config(method):
    return TrainConfig(method=method, episodes=EPISODES, k=100, states_per_batch=200, dqn=DQN)


def stored(run_dir: Path) -> dict[str, bytes]:
    return {name: (run_dir / name).read_bytes() for name in ("episodes.parquet", "states.parquet",
                                                           "greedy.parquet")}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """All three methods, all seeds, in one lockstep chunk, in this process."""
    root = tmp_path_factory.mktemp("reference")
    dirs = engine.run_sweep([config(m) for m in METHODS], SEEDS, coverage=None, root=root,
                            workers=1, chunk_size=len(SEEDS) * len(METHODS), progress=False)
    return {m: stored(dirs[config(m).hash]) for m in METHODS}


def test_runs_are_long_enough_to_show_rounding(reference):
    import io

    import pandas as pd

    episodes = pd.read_parquet(io.BytesIO(reference["baseline"]["episodes.parquet"]))
    assert episodes.groupby("seed")["episode"].max().eq(EPISODES).all()
    assert episodes["length"].sum() > 4 * 2_000  # thousands of updates per seed


@pytest.mark.parametrize("workers", [2, 3])
def test_worker_count_does_not_change_a_byte(reference, tmp_path, workers):
    dirs = engine.run_sweep([config(m) for m in METHODS], SEEDS, coverage=None, root=tmp_path,
                            workers=workers, progress=False)
    for method in METHODS:
        assert stored(dirs[config(method).hash]) == reference[method], method


def test_method_alone_in_chunks_of_one_equals_the_sweep(reference, tmp_path):
    run_dir = engine.run_config(config("coverage"), SEEDS, coverage=None, root=tmp_path,
                                workers=1, chunk_size=1, progress=False)
    assert stored(run_dir) == reference["coverage"]


def test_dask_local_cluster_gives_the_same_bytes(reference, tmp_path, dask_client):
    dirs = engine.run_sweep([config(m) for m in ("baseline", "uniform")], SEEDS,
                            coverage=None, root=tmp_path, chunk_size=3,
                            executor=dask_client.get_executor(), progress=False)
    for method in ("baseline", "uniform"):
        assert stored(dirs[config(method).hash]) == reference[method], method


def test_cli_in_a_fresh_process_gives_the_same_bytes(reference, tmp_path):
    argv = [sys.executable, "-m", "replication", "run", "--env", "cartpole", "--method",
            "uniform", "--seeds", "0-3", "--episodes", str(EPISODES), "--k", "100",
            "--out", str(tmp_path), "--workers", "2", "--no-coverage",
            "--set", "states_per_batch=200", "--set", "dqn.hidden=32,32",
            "--set", "dqn.learning_starts=100", "--set", "dqn.exploration_steps=1000",
            "--set", "dqn.buffer_size=5000", "--set", "dqn.target_update_interval=100"]
    subprocess.run(argv, check=True, capture_output=True)
    run_dir = tmp_path / "cartpole" / "uniform" / config("uniform").hash
    assert stored(run_dir) == reference["uniform"]


def test_flushing_denormals_changes_no_byte(reference, tmp_path, monkeypatch):
    """`train_learner` flushes denormal floats to zero for speed; a run with them kept (the flag
    cleared again right after `train_learner` set it) stores the same bytes."""
    import torch

    from replication.experiment import engine as eng

    original = torch.set_flush_denormal
    monkeypatch.setattr(torch, "set_flush_denormal", lambda on: original(False))
    dirs = eng.run_sweep([config(m) for m in METHODS], SEEDS, coverage=None, root=tmp_path,
                         workers=1, chunk_size=len(SEEDS) * len(METHODS), progress=False)
    for method in METHODS:
        assert stored(dirs[config(method).hash]) == reference[method], method


def test_training_leaves_the_denormal_mode_as_it_found_it():
    import numpy as np

    from replication.experiment.training import flushing as _flushing, train_learner
    from replication.envs.tasks import CartPoleTask

    assert not _flushing()
    train_learner(CartPoleTask([0]), [0], 2, DQN, k=1, states_per_batch=10)
    assert not _flushing()
    assert np.float32(1e-39) != 0  # subnormals representable again (hypothesis needs them)
