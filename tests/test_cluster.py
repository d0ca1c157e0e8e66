"""The CLI and `make reproduce` on an existing dask cluster (`--scheduler`): a scheduler and two
workers started as separate processes on localhost store the same merged bytes, tables and
figures as a local run, and a worker killed mid-chunk or mid-notebook loses nothing (its chunk
is redone elsewhere; nothing is merged twice)."""

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from replication.experiment.cluster import ClusterError, default, use_scheduler
from replication.experiment.codepaths import PINNED
from replication.experiment.paths import REPO
from replication.tools.cli import main as cli

distributed = pytest.importorskip("distributed")
DASK = str(Path(sys.executable).with_name("dask"))
RUN = ["run", "--env", "cartpole", "--method", "coverage", "--seeds", "0-5", "--episodes", "90",
       "--k", "30", "--chunk-size", "1", "--set", "dqn.learning_starts=50",
       "--set", "dqn.hidden=32,32", "--set", "states_per_batch=100", "--set", "eval_every=30",
       "--coverage-set", "reference_states=200", "--coverage-set", "per_batch_fit_states=40"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(*args, env=None) -> subprocess.Popen:
    return subprocess.Popen([DASK, *args], cwd=REPO, env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=30)


def tables(run_dir: Path) -> dict[str, bytes]:
    found = sorted(run_dir.glob("*.parquet")) + sorted(run_dir.glob("coverage/*/*.parquet"))
    return {str(p.relative_to(run_dir)): p.read_bytes() for p in found}


@pytest.fixture
def cluster():
    address = f"tcp://127.0.0.1:{free_port()}"
    env = {**os.environ, **PINNED}
    processes = [start("scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1],
                       "--no-dashboard", env=env)]
    try:
        processes += [start("worker", address, "--nthreads", "1", "--no-dashboard", "--name",
                            f"w{i}", "--no-nanny", env=env) for i in range(2)]
        with distributed.Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        yield address, processes
    finally:
        for process in processes:
            stop(process)


def test_a_cluster_run_merges_the_bytes_of_a_local_run_and_survives_a_killed_worker(
        cluster, tmp_path, capsys):
    address, processes = cluster
    assert cli([*RUN, "--out", str(tmp_path / "local"), "--workers", "1"]) == 0
    local = Path(capsys.readouterr().out.split("networks): ")[1].split()[0])
    remote = subprocess.Popen([sys.executable, "-m", "replication", *RUN, "--out",
                               str(tmp_path / "cluster"), "--scheduler", address], cwd=REPO,
                              stdout=subprocess.PIPE, text=True)
    with distributed.Client(address, timeout="60s") as client:
        deadline = time.monotonic() + 120
        # one snapshot of each: a worker the scheduler lists as processing may not be in the
        # (periodically refreshed) worker info yet
        while not any(tasks and client.scheduler_info()["workers"].get(w, {}).get("name") == "w0"
                      for w, tasks in client.processing().items()):
            assert time.monotonic() < deadline, "worker w0 never got a chunk"
            time.sleep(0.05)
    stop(processes[1])  # w0, mid-chunk
    out, _ = remote.communicate(timeout=600)
    assert remote.returncode == 0, out
    run_dir = Path(out.split("networks): ")[1].split()[0])
    assert tables(run_dir) == tables(local) and tables(local)
    episodes = pd.read_parquet(run_dir / "episodes.parquet")
    assert not episodes.duplicated(["seed", "episode"]).any()


def test_unpinned_workers_are_refused_by_name(tmp_path, capsys):
    address = f"tcp://127.0.0.1:{free_port()}"
    bare = {k: v for k, v in os.environ.items() if k not in PINNED}
    processes = [start("scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1],
                       "--no-dashboard", env=bare)]
    try:
        processes.append(start("worker", address, "--nthreads", "1", "--no-dashboard",
                               "--no-nanny", env=bare))
        with distributed.Client(address, timeout="60s") as client:
            client.wait_for_workers(1, timeout=120)
        assert cli([*RUN, "--out", str(tmp_path), "--scheduler", address]) == 1
        said = capsys.readouterr().err
        assert said.startswith("error: refused: dask workers without the pinned code paths")
        assert "OPENBLAS_CORETYPE" in said and said.count("\n") == 1
        with pytest.raises(ClusterError, match="refused: .*OPENBLAS_CORETYPE"):
            use_scheduler(address)  # a notebook's scheduler parameter: refused the same way
        assert default() == (None, None)
    finally:
        for process in processes:
            stop(process)


TIMINGS = ("dessca_cost.md", "seconds")
"""What measures time, and so differs between any two runs: the DESSCA cost table, and any
displayed table with a column of seconds."""


def outputs(folder: Path, run: Path) -> dict[str, bytes]:
    """Every table and figure a run wrote (by name), and every executed copy's displayed results
    (markdown, images, tables; not its streams and progress bars, which hold timings and where the
    work ran), by notebook, with the run's folder and scheduler address written as placeholders;
    `TIMINGS` left out."""
    import nbformat

    from replication.tools.executed import WIDGET

    found = {p.relative_to(folder / "figures").as_posix(): p.read_bytes()
             for p in sorted((folder / "figures").rglob("*"))
             if p.suffix in (".csv", ".md", ".png", ".pdf") and p.name not in TIMINGS}
    for copy in sorted(folder.rglob("*.ipynb")):
        shown = [repr(o.get("data", {})) for c in nbformat.read(copy, as_version=4).cells
                 if c.cell_type == "code" for o in c.outputs
                 if o.output_type in ("display_data", "execute_result")
                 and WIDGET not in o.get("data", {})]
        shown = [re.sub(r"'scheduler': '[^']*'", "'scheduler': ''", s.replace(str(run), "<run>"))
                 for s in shown if TIMINGS[1] not in s]
        found[f"{copy.parent.name}/{copy.name}"] = repr(shown).encode()
    return found


ON_THE_CLUSTER = ("01_cartpole", "03_learners", "04_beyond", "05_verdict", "06_agent_coverage",
                  "07_highway_verdict")
"""The notebooks the cluster test runs: one for each kind of task a notebook sends to a cluster,
closed under `reproduce.DEPENDS` (01: CartPole training, per-batch and reference passes, the
fit-size maps; 03: every learner; 04: the other envs, DESSCA's starts, batches by env steps; 05:
a study and its pooled maps; 06: the t-SNE settings' refits; 07: highway training with greedy
checkpoints). The others send nothing new (02 and 09: 07's and 04's tasks; 08: 05's and 06's;
00: no scheduler), and all ten run in `tiny_runs`."""


def test_make_reproduce_on_a_cluster_writes_the_bytes_of_local_runs_despite_a_killed_worker(
        cluster, tiny_runs, tmp_path):
    """``make reproduce SCHEDULER=...`` at the tests' scale: a notebook of every kind of cluster
    task (`ON_THE_CLUSTER`) side by side on the two-worker cluster, worker w0 killed once it
    computes (a replacement joins), writes every table, figure and displayed result of the
    same notebooks run on this machine."""
    from replication.tools.reproduce import DEPENDS, _scheduler, notebooks

    address, processes = cluster
    assert _scheduler("05_verdict", address) == {"scheduler": address}
    assert _scheduler("00_apc", address) == {} and _scheduler("05_verdict", "") == {}
    assert all(set(DEPENDS.get(s, ())) <= set(ON_THE_CLUSTER) for s in ON_THE_CLUSTER)
    assert all(_scheduler(s, address) for s in ON_THE_CLUSTER)
    run = subprocess.Popen([sys.executable, "-m", "replication.tools.reproduce", "--tiny",
                            "--into", str(tmp_path), "--scheduler", address,
                            "--only", *ON_THE_CLUSTER], cwd=REPO,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    with distributed.Client(address, timeout="60s") as client:
        deadline = time.monotonic() + 300
        while not any(tasks and client.scheduler_info()["workers"].get(w, {}).get("name") == "w0"
                      for w, tasks in client.processing().items()):
            assert time.monotonic() < deadline and run.poll() is None, "w0 never got a task"
            time.sleep(0.05)
    stop(processes[1])  # w0, mid-notebook
    processes.append(start("worker", address, "--nthreads", "1", "--no-dashboard", "--name",
                           "w2", "--no-nanny", env={**os.environ, **PINNED}))
    said, _ = run.communicate(timeout=1200)
    assert run.returncode == 0, said
    stems = [p.stem for p in notebooks(list(ON_THE_CLUSTER))]
    assert f"{len(stems)} of {len(stems)} notebooks side by side on {address}" in said
    local: dict[str, bytes] = {}
    for stem in stems:
        folder, _ = tiny_runs(stem)
        for name, content in outputs(folder, folder).items():
            local[name.replace(f"{folder.name}/executed.ipynb", f"executed/{stem}.ipynb")] = content
    remote = outputs(tmp_path, tmp_path)
    assert sorted(remote) == sorted(local) and len(local) > 40
    differ = [name for name in local if remote[name] != local[name]]
    assert not differ, f"differ on the cluster: {differ}"


def test_a_worker_that_leaves_while_asked_for_its_code_paths_is_not_refused():
    from distributed.comm.core import CommClosedError

    from replication.experiment.cluster import _refuse_unpinned

    class Client:
        def __init__(self, answers):
            self.answers = answers

        def run(self, function, on_error="raise"):
            assert on_error == "return"
            return self.answers

    _refuse_unpinned(Client({"w0": [], "w1": CommClosedError("Address removed.")}), "tcp://x")
    with pytest.raises(ClusterError, match="w0: MKL_CBWR"):
        _refuse_unpinned(Client({"w0": ["MKL_CBWR is unset"], "w1": []}), "tcp://x")
    with pytest.raises(ZeroDivisionError):
        _refuse_unpinned(Client({"w0": ZeroDivisionError("in pin")}), "tcp://x")
