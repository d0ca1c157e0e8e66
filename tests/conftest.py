"""Import `replication` before any test module imports numpy or torch, so that its code-path
pinning (`replication.experiment.codepaths`) is in effect for a bare ``pytest`` too, not only ``make test``."""

import replication  # noqa: F401

import pytest  # noqa: E402

LONGEST_FIRST = ("test_notebooks.py", "test_cluster.py", "test_nbval.py", "test_highway_exact.py",
                 "test_store_integrity.py", "test_front_page.py", "test_digests.py",
                 "test_cli.py", "test_determinism.py", "test_engine.py")
"""The test files that take longest (``pytest --durations``), longest first: collected first, so
that under ``make test`` (``--dist loadfile --no-loadscope-reorder``: files in collection order)
the xdist workers start on them and finish together rather than one waiting on a long file
started last."""


def pytest_collection_modifyitems(items):
    """`LONGEST_FIRST`'s files first, each file's tests in their own order."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


@pytest.fixture(autouse=True, scope="session")
def _sb3_logs_in_a_test_folder(tmp_path_factory):
    """SB3's logger makes a ``SB3-<time>`` folder in the system temp dir per `learn` unless
    ``SB3_LOGDIR`` names one: the tests' go to pytest's own temp folder."""
    import os

    os.environ.setdefault("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3_logs")))
    yield


@pytest.fixture
def tiny_dqn():
    """A DQN that learns within a dozen CartPole episodes: the engine tests' learner."""
    from replication.dqn import DQNConfig

    return DQNConfig(learning_starts=50, exploration_steps=300, buffer_size=1_000,
                     target_update_interval=50)


@pytest.fixture
def tiny_train(tiny_dqn):
    """``make(method="coverage", **fields)``: a 12-episode CartPole `TrainConfig` (batches of 6
    episodes, 100 states each, no greedy evaluation) under `tiny_dqn`, `fields` overriding."""
    from replication.experiment.config import TrainConfig

    def make(method: str = "coverage", **fields):
        return TrainConfig(**{"method": method, "episodes": 12, "k": 6, "states_per_batch": 100,
                              "eval_every": 0, "dqn": tiny_dqn, **fields})
    return make


@pytest.fixture
def tiny_store(tmp_path):
    """An empty store root (what ``data/runs`` is to the notebooks)."""
    root = tmp_path / "runs"
    root.mkdir()
    return root


@pytest.fixture
def dask_client():
    """A client of an in-process dask cluster of two single-threaded workers."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            yield client


def _side_by_side(jobs: dict) -> dict:
    """``stem -> (parameters, executed copy)``: each notebook run, as many at once as there are
    cores, each in a spawned process (papermill changes the working directory); ``stem -> its
    error`` (None where it ran to the end). A notebook that reads another's outputs
    (`reproduce.DEPENDS`: a study's declared inputs) runs in a later wave, with that notebook's
    study folders copied into its own figures folder, as one run's folder holds them."""
    import os
    import shutil
    from pathlib import Path

    from replication.experiment.paths import NOTEBOOKS
    from replication.tools.reproduce import DEPENDS, _notebook_pool, _timed

    errors: dict = {}
    while len(errors) < len(jobs):  # waves: a notebook runs once every input it reads has run
        wave = [s for s in jobs if s not in errors
                and all(d in errors for d in DEPENDS.get(s, ()) if d in jobs)]
        if not wave:
            raise ValueError(f"the notebooks' inputs form a cycle: {sorted(set(jobs) - set(errors))}")
        for stem in wave:
            for read in (d for d in DEPENDS.get(stem, ()) if d in jobs):
                source = Path(jobs[read][0]["figures_dir"]) / "studies"
                if source.exists():
                    shutil.copytree(source, Path(jobs[stem][0]["figures_dir"]) / "studies",
                                    dirs_exist_ok=True)
        with _notebook_pool(os.cpu_count() or 1) as pool:
            futures = {stem: pool.submit(_timed, NOTEBOOKS / f"{stem}.ipynb", *jobs[stem])
                       for stem in wave}
            errors.update({stem: future.exception() for stem, future in futures.items()})
    return {stem: errors[stem] for stem in jobs}


def _once_per_session(tmp_path_factory, name: str, compute):
    """`compute()`'s picklable result, computed once per test session: under pytest-xdist each
    worker is a session of its own, so the first worker to ask computes it under a file lock in
    the run's shared temporary folder and the others read it (pytest-xdist's documented recipe
    for session fixtures that must run once)."""
    import os
    import pickle

    from filelock import FileLock

    root = tmp_path_factory.getbasetemp()
    if "PYTEST_XDIST_WORKER" in os.environ:
        root = root.parent  # the folder every worker's own basetemp lies in
    done = root / f"{name}.pickle"
    with FileLock(str(done) + ".lock"):
        if done.exists():
            return pickle.loads(done.read_bytes())
        result = compute()
        partial = done.with_suffix(".partial")
        partial.write_bytes(pickle.dumps(result))
        partial.replace(done)
        return result


def _picklable(error: BaseException | None) -> BaseException | None:
    """`error`, or a RuntimeError carrying its text where it does not survive pickling (a
    papermill error's constructor takes more than its message)."""
    import pickle

    if error is None:
        return None
    try:
        pickle.loads(pickle.dumps(error))
        return error
    except Exception:  # noqa: BLE001 -- any exception type a notebook raised
        return RuntimeError(f"{type(error).__name__}: {error}")


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory):
    """``run(stem)``: the notebook executed once per test run at the tests' scale (its ``tiny``
    values over its ``quick`` ones, as ``reproduce --tiny`` passes them) into a folder of its
    own, returned with whether the runs left the committed ``figures/`` and ``data/`` (their
    smoke folders aside) untouched. The first call runs every notebook, as many at once as
    there are cores (each in a process of its own, one worker each), once for all xdist
    workers (`_once_per_session`). Shared by the notebook tests and the cluster test that
    compares with them."""
    from replication.experiment.paths import NOTEBOOKS, REPO
    from replication.tools.notebook import QUICK_DIRS
    from replication.tools.reproduce import notebooks, plan

    smoke = [(NOTEBOOKS / folder).resolve() for folder in QUICK_DIRS.values()]

    def snapshot(folder):
        """Every file's time, the smoke folders aside (``make test`` runs nbval into them
        beside the suite)."""
        return {str(p): p.stat().st_mtime_ns for p in folder.rglob("*")
                if p.is_file() and not any(p.is_relative_to(q) for q in smoke)}

    def run_all() -> dict:
        folders = {p.stem: tmp_path_factory.mktemp(p.stem) for p in notebooks()}
        committed = {name: snapshot(REPO / name) for name in ("figures", "data")}
        errors = _side_by_side({stem: (plan("tiny", folder).parameters[stem],
                                       folder / "executed.ipynb")
                                for stem, folder in folders.items()})
        untouched = {name: snapshot(REPO / name) for name in ("figures", "data")} == committed
        return {stem: (folder, untouched, _picklable(errors[stem]))
                for stem, folder in folders.items()}

    done: dict[str, tuple] = {}

    def run(stem: str):
        if not done:
            done.update(_once_per_session(tmp_path_factory, "tiny_runs", run_all))
        folder, untouched, error = done[stem]
        if error is not None:
            raise error
        return folder, untouched
    return run
