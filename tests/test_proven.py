"""The exact rewrites know what they were proven against: the switch that turns them off leaves
every stored byte as it is, and a version other than the proven one falls back with a warning."""

import hashlib
import io
import warnings
from dataclasses import replace

import pytest

from replication.experiment.config import CoverageConfig, TrainConfig
from replication.experiment.engine import run_sweep
from replication.experiment.results import load
from replication.fast import proven
from replication.fast.proven import PROVEN, SWITCH, Proof, RewriteWarning, enabled


def sweep_digests(root) -> dict[str, str]:
    """A small sweep through every rewrite: CartPole (the vector step, Adam, the backward, the
    t-SNE descent, the k-d tree placement) and highway (its fast classes)."""
    coverage = CoverageConfig(reference_states=300, per_batch_fit_states=60)
    configs = [TrainConfig(method="coverage", episodes=30, k=15, states_per_batch=200,
                           eval_every=15, eval_episodes=2)]
    highway = TrainConfig.default("highway", "uniform")
    configs.append(replace(highway, episodes=4, k=2, states_per_batch=100,
                           dqn=replace(highway.dqn, learning_starts=20, hidden=(32, 32))))
    configs[0] = replace(configs[0], dqn=replace(configs[0].dqn, learning_starts=50))
    out = {}
    for config in configs:
        run_sweep([config], [0, 1], coverage=coverage, root=root, workers=1, progress=False)
        tables = load(root, config, coverage, seeds=[0, 1])
        for kind in ("episodes", "states", "greedy", "coverage", "embeddings"):
            frame = getattr(tables, kind)
            if frame is not None:
                buffer = io.BytesIO()
                frame.to_parquet(buffer, index=False)
                out[f"{config.env}/{kind}"] = hashlib.sha256(buffer.getvalue()).hexdigest()
    return out


def test_every_rewrite_is_proven_against_an_installed_version():
    assert all(enabled(name) for name in PROVEN)


def test_the_switch_turns_every_rewrite_off_and_changes_no_stored_byte(tmp_path, monkeypatch):
    calls = []
    original = proven.enabled

    def spy(name):
        calls.append(name)
        return original(name)

    for module in ("replication.fast.torch", "replication.fast.highway", "replication.fast.gymnasium",
                   "replication.fast.neighbors"):
        monkeypatch.setattr(f"{module}.enabled", spy, raising=False)
    monkeypatch.setattr(proven, "enabled", spy)
    on = sweep_digests(tmp_path / "on")
    assert set(calls) == set(PROVEN), "a rewrite the sweep never asked about"
    monkeypatch.setenv(SWITCH, "1")
    assert not any(original(name) for name in PROVEN)
    off = sweep_digests(tmp_path / "off")
    assert on == off


def test_another_version_falls_back_and_warns_once(monkeypatch):
    monkeypatch.setitem(PROVEN, "tsne_descent", Proof("openTSNE", "0.0.1", "the descent",
                                                      architecture="x86_64"))
    monkeypatch.setattr(proven, "_DECIDED", {})
    with pytest.warns(RewriteWarning, match="proven against openTSNE 0.0.1 on x86_64, found "
                                            "openTSNE 1.0.4"):
        assert not enabled("tsne_descent")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not enabled("tsne_descent")


def test_another_architecture_falls_back(monkeypatch):
    monkeypatch.setattr(proven, "_DECIDED", {})
    monkeypatch.setattr(proven.platform, "machine", lambda: "aarch64")
    with pytest.warns(RewriteWarning, match="found openTSNE 1.0.4 on aarch64"):
        assert not enabled("tsne_descent")
    assert enabled("highway")  # proven on no particular architecture


def test_a_fallen_back_fit_is_openTSNEs_own(monkeypatch):
    import numpy as np

    from replication import coverage

    x = np.random.default_rng(0).normal(size=(80, 4))
    ours = coverage._fit_tsne(x, 30.0, 0, None)[0]
    monkeypatch.setenv(SWITCH, "1")
    theirs = coverage._fit_tsne(x, 30.0, 0, None)[0]
    assert np.array_equal(ours, theirs)
