"""Tests of the experiment engine: store, resume, reproducibility, executors, lockstep groups."""

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pandas as pd
import pytest
import torch

import replication.experiment.engine as engine
from replication.experiment.planning import split
from replication.experiment.results import load
from replication.experiment.config import CoverageConfig, TrainConfig
from replication.dqn import DQNConfig
from replication.methods import CoverageParams
from replication.experiment.measure import reference_map
from replication.experiment.provenance import code_fingerprint
from replication.experiment.store import RunStore

TINY_DQN = DQNConfig(learning_starts=50, exploration_steps=300, buffer_size=1_000,
                     target_update_interval=50)
COVERAGE = CoverageConfig(reference_states=200, per_batch_fit_states=40, embedding_seeds=(0,))
TRAINING = code_fingerprint("training")


def tiny(method="coverage", **kw):
    return TrainConfig(method=method, episodes=12, k=6, states_per_batch=100, dqn=TINY_DQN, **kw)


def files(run_dir):
    return {p.relative_to(run_dir): p.read_bytes() for p in sorted(run_dir.rglob("*.parquet"))}


def test_run_writes_the_documented_files(tmp_path):
    config = tiny()
    out = engine.run_config(config, [0, 1], coverage=COVERAGE, root=tmp_path, workers=1, progress=False)
    assert out == tmp_path / "cartpole" / "coverage" / config.hash
    meta = json.loads((out / "config.json").read_text())
    assert meta["train"]["method"] == "coverage" and "git_commit" in meta and "versions" in meta
    tables = load(tmp_path, config, COVERAGE)
    episodes = tables.episodes
    assert set(episodes.columns) >= {"seed", "episode", "return", "length", "start_x",
                                     "start_theta", "explored", "start_epsilon", "dqn_epsilon"}
    assert episodes.groupby("seed").size().tolist() == [12, 12]
    assert episodes["start_epsilon"].iloc[:3].tolist() == pytest.approx([1.0, 0.998, 0.998**2])
    states = tables.states
    assert sorted(states["episode"].unique()) == [6, 12]
    assert {"s0", "s1", "s2", "s3", "q_first_action"} <= set(states.columns)
    coverage = tables.coverage
    assert set(coverage["mode"]) == {"reference", "per-batch"}
    assert len(coverage) == 2 * 2 * 2 and coverage["apc"].between(0, 1).all()
    embeddings = tables.embeddings
    assert set(embeddings["seed"]) == {0} and np.isfinite(embeddings[["x", "y"]]).all().all()
    networks = RunStore(tmp_path, "cartpole", "coverage", config.hash).networks()
    assert set(networks) == {0, 1} and all(t.shape[0] == 1 for t in networks[0].values())


def test_same_config_and_seeds_give_byte_identical_files(tmp_path):
    a = engine.run_config(tiny(), [0, 1], coverage=COVERAGE, root=tmp_path / "a", workers=1,
                   progress=False)
    b = engine.run_config(tiny(), [0, 1], coverage=COVERAGE, root=tmp_path / "b", workers=1,
                   progress=False)
    fa, fb = files(a), files(b)
    assert fa.keys() == fb.keys() and len(fa) >= 6
    assert fa == fb


def test_chunking_does_not_change_the_episodes(tmp_path):
    whole = engine.run_config(tiny("baseline"), [0, 1, 2], coverage=None, root=tmp_path / "a",
                       workers=1, progress=False)
    split = engine.run_config(tiny("baseline"), [0, 1, 2], coverage=None, root=tmp_path / "b",
                       workers=1, chunk_size=1, progress=False)
    ea = pd.read_parquet(whole / "episodes.parquet")
    eb = pd.read_parquet(split / "episodes.parquet")
    pd.testing.assert_frame_equal(ea, eb)


def test_rerun_reuses_and_interrupted_sweep_resumes(tmp_path, monkeypatch):
    config = tiny("uniform")
    calls, failed = [], []
    real = engine.train_chunk

    def flaky(parts, root, progress=False):
        calls.append([s for _, seeds in parts for s in seeds])
        if len(calls) == 2 and not failed:
            failed.append(True)
            raise RuntimeError("killed midway")
        return real(parts, root, progress)

    monkeypatch.setattr(engine, "train_chunk", flaky)
    with pytest.raises(RuntimeError, match="killed midway"):
        engine.run_config(config, [0, 1, 2], coverage=None, root=tmp_path, workers=1, chunk_size=1,
                   progress=False)
    store = RunStore(tmp_path, "cartpole", "uniform", config.hash)
    assert store.finished_seeds(TRAINING) == {0}
    assert not list(tmp_path.rglob("*.tmp")), "a killed run left a partial file"
    first = {p: p.stat().st_mtime_ns for p in store.chunks.iterdir()}
    assert len(first) == 5  # four files and the manifest of seed 0's chunk
    calls.clear()
    engine.run_config(config, [0, 1, 2], coverage=None, root=tmp_path, workers=1, chunk_size=1,
               progress=False)
    assert calls == [[1], [2]]  # seed 0 was not recomputed
    assert all(p.stat().st_mtime_ns == t for p, t in first.items())
    calls.clear()
    engine.run_config(config, [0, 1, 2], coverage=None, root=tmp_path, workers=1, progress=False)
    assert calls == []


def test_unreadable_chunk_is_redone(tmp_path):
    config = tiny("baseline")
    out = engine.run_config(config, [0], coverage=None, root=tmp_path, workers=1, progress=False)
    chunk = next((out / "chunks").glob("*.episodes.parquet"))
    chunk.write_bytes(b"not parquet")
    store = RunStore(tmp_path, "cartpole", "baseline", config.hash)
    with pytest.warns(UserWarning, match=f"{chunk.name} does not match its manifest"):
        assert store.finished_seeds(TRAINING) == set()
    engine.run_config(config, [0], coverage=None, root=tmp_path, workers=1, progress=False)
    assert store.finished_seeds(TRAINING) == {0}


def test_changed_config_gets_a_new_directory(tmp_path):
    a = engine.run_config(tiny(), [0], coverage=None, root=tmp_path, workers=1, progress=False)
    b = engine.run_config(tiny(starts=CoverageParams(sigma=0.05)), [0], coverage=None, root=tmp_path, workers=1,
                   progress=False)
    assert a != b and a.exists() and b.exists()


def test_coverage_change_needs_no_retraining(tmp_path, monkeypatch):
    config = tiny()
    engine.run_config(config, [0], coverage=COVERAGE, root=tmp_path, workers=1, progress=False)
    monkeypatch.setattr(engine, "train_chunk", lambda *a, **k: pytest.fail("retrained"))
    other = CoverageConfig(cell_size=5.0, modes=("reference",), reference_states=200)
    engine.run_config(config, [0], coverage=other, root=tmp_path, workers=1, progress=False)
    tables = load(tmp_path, config, other)
    assert set(tables.coverage["mode"]) == {"reference"}


def test_reference_map_is_shared_and_cached(tmp_path):
    first = reference_map(tmp_path, tiny(), COVERAGE)
    again = reference_map(tmp_path, tiny("baseline"), COVERAGE)
    assert np.array_equal(first.embedding, again.embedding)
    assert len(list(tmp_path.rglob("map.parquet"))) == 1
    assert reference_map(tmp_path, tiny(), COVERAGE) is again  # loaded once per process


def test_a_changed_reference_map_file_is_loaded_anew(tmp_path):
    import json

    from replication.experiment.store import ReferenceCache

    reference_map(tmp_path, tiny(), COVERAGE)  # fitted and saved
    first = reference_map(tmp_path, tiny(), COVERAGE)  # loaded
    assert reference_map(tmp_path, tiny(), COVERAGE) is first
    info = next(tmp_path.rglob("map.json"))
    cache = ReferenceCache(tmp_path, "cartpole", info.parent.name)
    arrays = {**first.to_arrays(), "embedding": first.embedding + 1.0}
    cache.save(arrays, {k: v for k, v in json.loads(info.read_text()).items()
                        if k not in ("mean", "scale", "perplexity", "table")})
    changed = reference_map(tmp_path, tiny(), COVERAGE)
    assert changed is not first and np.array_equal(changed.embedding, first.embedding + 1.0)


def test_any_executor_runs_the_sweep(tmp_path):
    with ThreadPoolExecutor(2) as pool:
        out = engine.run_sweep([tiny("baseline"), tiny("coverage")], [0, 1], coverage=None,
                               root=tmp_path, executor=pool, chunk_size=1, progress=False)
    assert len(out) == 2
    for run_dir in out.values():
        assert pd.read_parquet(run_dir / "episodes.parquet")["seed"].nunique() == 2


def test_dask_local_cluster_executor(tmp_path, dask_client):
    out = engine.run_config(tiny("baseline"), [0, 1], coverage=None, root=tmp_path,
                            executor=dask_client.get_executor(), chunk_size=1, progress=False)
    assert pd.read_parquet(out / "episodes.parquet")["seed"].nunique() == 2


def test_saved_networks_load_with_weights_only(tmp_path):
    out = engine.run_config(tiny("baseline"), [0], coverage=None, root=tmp_path, workers=1,
                     progress=False)
    path = next((out / "chunks").glob("*.networks.pt"))
    loaded = torch.load(path, weights_only=True)
    assert loaded["seeds"].tolist() == [0]


# ----------------------------------------------------------------------------- lockstep groups, references


def test_methods_sharing_a_lockstep_run_match_separate_runs(tmp_path):
    configs = [tiny("baseline"), tiny("coverage"), tiny("uniform")]
    mixed = engine.run_sweep(configs, [0, 1], coverage=None, root=tmp_path / "mixed",
                             workers=1, chunk_size=6, progress=False)
    for config in configs:
        alone = engine.run_config(config, [0, 1], coverage=None, root=tmp_path / config.method,
                           workers=1, progress=False)
        pd.testing.assert_frame_equal(pd.read_parquet(mixed[config.hash] / "episodes.parquet"),
                                      pd.read_parquet(alone / "episodes.parquet"))


def test_pooled_reference_depends_on_its_members_and_is_never_reused(tmp_path):
    from replication.experiment.measure import coverage_id, reference_identity

    configs = [tiny("baseline"), tiny("coverage"), tiny("uniform")]
    engine.run_sweep(configs, [0, 1], coverage=None, root=tmp_path, workers=1, progress=False)
    two = CoverageConfig(reference="pooled", pooled_methods=("baseline", "coverage"),
                         reference_states=200, per_batch_fit_states=40, modes=("reference",))
    three = CoverageConfig(reference="pooled", pooled_methods=("baseline", "coverage", "uniform"),
                           reference_states=200, per_batch_fit_states=40, modes=("reference",))
    key_two = reference_identity(tmp_path, configs[0], two, [0, 1])
    key_three = reference_identity(tmp_path, configs[0], three, [0, 1])
    assert [m["method"] for m in key_three["members"]] == ["baseline", "coverage", "uniform"]
    assert coverage_id(tmp_path, configs[0], two, [0, 1]) != coverage_id(
        tmp_path, configs[0], three, [0, 1])
    assert reference_identity(tmp_path, configs[0], two, [0]) != key_two  # other seeds, other pool
    engine.run_sweep(configs, [0, 1], coverage=two, root=tmp_path, workers=1, progress=False)
    engine.run_sweep(configs, [0, 1], coverage=three, root=tmp_path, workers=1, progress=False)
    maps = list((tmp_path / "cartpole" / "reference").iterdir())
    assert len(maps) == 2  # the three-method pool was fitted anew, not reused
    tables = load(tmp_path, configs[1], three, [0, 1])
    assert tables.coverage["apc"].between(0, 1).all()
    assert tables.coverage["outside"].between(0, 1).all()


def test_default_reference_is_fitted_on_the_envs_own_starts(tmp_path):
    from replication.experiment.measure import reference_map

    box = reference_map(tmp_path, tiny(), CoverageConfig(reference_states=300))
    default = reference_map(tmp_path, tiny(), CoverageConfig(reference="default",
                                                              reference_states=300))
    # CartPole's own starts keep the cart near the centre: a much narrower spread of x
    assert default.states[:, 0].std() < 0.5 * box.states[:, 0].std()
    assert default.outside_share(box.states) > box.outside_share(box.states)


@pytest.mark.parametrize("size", [1, 4, 7, 100])
def test_split_gives_every_chunk_its_share_of_every_method(size):
    configs = [tiny(m) for m in ("baseline", "coverage", "uniform", "dessca")]
    pairs = [(c, s) for c in configs for s in range(10)]
    jobs = split(pairs, size)
    got = [(c.method, s) for parts in jobs for c, seeds in parts for s in seeds]
    assert sorted(got) == sorted((c.method, s) for c, s in pairs)  # each pair once
    assert all(sum(len(seeds) for _, seeds in parts) <= size for parts in jobs)
    for parts in jobs:  # parts keep the configs' order, seeds sorted
        assert [c.method for c, _ in parts] == [m for m in ("baseline", "coverage", "uniform", "dessca")
                                                if m in {c.method for c, _ in parts}]
        assert all(seeds == sorted(seeds) for _, seeds in parts)


def test_split_in_two_halves_every_method():
    configs = [tiny(m) for m in ("baseline", "coverage", "uniform", "dessca")]
    jobs = split([(c, s) for c in configs for s in range(50)], 100)
    assert [[(c.method, seeds) for c, seeds in parts] for parts in jobs] == [
        [(c.method, list(range(25))) for c in configs],
        [(c.method, list(range(25, 50))) for c in configs]]


def merged(run_dir):
    """The merged tables of a run and of its APC (not the chunks, whose names follow the
    chunking)."""
    paths = [*run_dir.glob("*.parquet"), *run_dir.glob("coverage/*/*.parquet")]
    return {p.relative_to(run_dir): p.read_bytes() for p in sorted(paths)}


@pytest.fixture(scope="module")
def one_phase_after_the_other(tmp_path_factory):
    root = tmp_path_factory.mktemp("sequential")
    configs = [tiny("baseline"), tiny("coverage")]
    dirs = engine.run_sweep(configs, [0, 1, 2], coverage=COVERAGE, root=root, workers=1,
                            progress=False)
    return configs, {h: merged(d) for h, d in dirs.items()}


def test_pipelined_sweep_stores_the_bytes_of_one_phase_after_the_other(
        one_phase_after_the_other, tmp_path):
    # seed 0 trained beforehand: the pipeline measures stored runs and fresh chunks alike
    configs, expected = one_phase_after_the_other
    engine.run_sweep(configs, [0], coverage=None, root=tmp_path, workers=1, progress=False)
    with ThreadPoolExecutor(2) as pool:
        dirs = engine.run_sweep(configs, [0, 1, 2], coverage=COVERAGE, root=tmp_path,
                                executor=pool, chunk_size=1, progress=False)
    assert {h: merged(d) for h, d in dirs.items()} == expected
    assert all(any(p.parts[0] == "coverage" for p in expected[c.hash]) for c in configs)


def test_pipelined_sweep_on_a_process_pool(one_phase_after_the_other, tmp_path, monkeypatch):
    configs, expected = one_phase_after_the_other
    dirs = engine.run_sweep(configs, [0, 1, 2], coverage=COVERAGE, root=tmp_path, workers=2,
                            progress=False)
    assert {h: merged(d) for h, d in dirs.items()} == expected
    for job in ("_train_job", "_measure_job"):
        monkeypatch.setattr(engine, job, lambda *a, **k: pytest.fail("recomputed"))
    engine.run_sweep(configs, [0, 1, 2], coverage=COVERAGE, root=tmp_path, workers=2,
                     progress=False)  # everything stored: nothing is submitted


def test_pipelined_sweep_on_a_dask_cluster(one_phase_after_the_other, tmp_path, dask_client):
    configs, expected = one_phase_after_the_other
    dirs = engine.run_sweep(configs, [0, 1, 2], coverage=COVERAGE, root=tmp_path,
                            executor=dask_client.get_executor(), chunk_size=2, progress=False)
    assert {h: merged(d) for h, d in dirs.items()} == expected


def test_a_rerun_says_how_many_runs_it_reused_and_labels_the_map_fit(tmp_path, capsys):
    engine.run_config(tiny("baseline"), [0, 1], coverage=COVERAGE, root=tmp_path, workers=2,
                      progress=True)
    first = capsys.readouterr().err
    assert "fitting the reference map (once per store)" in first and "reused" not in first
    engine.run_config(tiny("baseline"), [0, 1, 2], coverage=None, root=tmp_path, workers=2,
                      progress=True)
    assert "train (2 runs reused)" in capsys.readouterr().err
    engine.run_config(tiny("baseline"), [0, 1], coverage=COVERAGE, root=tmp_path, workers=2,
                      progress=True)
    out = capsys.readouterr()
    said = out.out + out.err
    assert "train: all 2 runs reused, none trained now (trained 20" in said  # when, and where
    assert f"stored in {tmp_path})" in said and "fitting the reference map" not in out.err
    engine.run_config(tiny("baseline"), [0, 1], coverage=COVERAGE, root=tmp_path, workers=2,
                      progress=True)
    out = capsys.readouterr()
    assert "reused" not in out.out + out.err  # said once per process, not at every sweep


def test_every_chunk_records_its_tasks_wall_time_and_id_for_the_scaling_benchmark(
        tiny_train, tiny_store):
    import json
    import sys

    from replication.experiment.config import CoverageConfig
    from replication.experiment.engine import run_sweep

    configs = [tiny_train("baseline"), tiny_train("coverage")]
    coverage = CoverageConfig(modes=("per-batch",), per_batch_fit_states=30)
    run_sweep(configs, [0, 1], coverage=coverage, root=tiny_store, workers=1, progress=False)
    training = [json.loads(p.read_text()) for p in tiny_store.glob("*/*/*/chunks/*.json")]
    measuring = [json.loads(p.read_text())
                 for p in tiny_store.glob("*/*/*/coverage/*/chunks/*.json")]
    assert len(training) == 2 and len(measuring) == 4  # a manifest per run and per measured seed
    assert all(m["timing"]["seconds"] > 0 for m in training + measuring)
    assert len({m["timing"]["job"] for m in training}) == 1  # both methods: one lockstep task
    from replication.experiment.paths import REPO

    sys.path.insert(0, str(REPO / "benchmarks"))
    import scaling

    costs = scaling.task_costs(tiny_store)
    assert len(costs.train) == 4 and len(costs.groups) == 1
    assert sum(costs.train.values()) == pytest.approx(training[0]["timing"]["seconds"])
    one, two = scaling.predict(costs, 1), scaling.predict(costs, 2)
    assert scaling.critical_path(costs) <= two <= one
    assert one == pytest.approx(sum(costs.train.values()) + sum(
        s for per_run in costs.measure.values() for s in per_run.values()))
