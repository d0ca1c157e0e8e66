"""Coverage by the agent: each stored state's episode step, APC of the states from step T, and
the t-SNE settings grid (the measures of `replication.studies.agent_coverage`)."""

import numpy as np
import pandas as pd
import pytest

import replication.experiment.engine as engine
from replication.experiment.results import load
from replication.coverage import CoverageTracker
from replication.experiment.config import CoverageConfig, TrainConfig
from replication.studies.measures import agent_lattice
from replication.experiment.measure import setting_sensitivity
from replication.experiment.store import state_columns
from replication.studies.agent_coverage import Setting

PER_BATCH = CoverageConfig(modes=("per-batch",), per_batch_fit_states=40, embedding_seeds=())


@pytest.fixture
def tiny(tiny_train):
    """`tiny_train` keeping every visited state (5000 per batch) unless told otherwise."""
    return lambda method="coverage", **kw: tiny_train(method, **{"states_per_batch": 5000, **kw})


def test_recording_steps_adds_a_step_column_and_changes_nothing_else(tmp_path, tiny):
    plain = engine.run_config(tiny(), [0, 1], root=tmp_path, workers=1, progress=False)
    steps = engine.run_config(tiny(record_steps=True), [0, 1], root=tmp_path, workers=1,
                              progress=False)
    assert plain != steps  # another identity, so neither run is reused for the other
    a = load(tmp_path, tiny()).states
    b = load(tmp_path, tiny(record_steps=True)).states
    assert "step" not in a.columns
    pd.testing.assert_frame_equal(a, b.drop(columns="step"))
    data = {k: v for k, v in tiny().__dict__.items() if k != "record_steps"}
    assert tiny().hash == TrainConfig(**data).hash  # the new field at its default: the same hash


def test_each_stored_step_counts_from_the_episodes_start_state(tmp_path, tiny):
    config = tiny(record_steps=True)  # states_per_batch above any batch: every state kept
    engine.run_config(config, [3], root=tmp_path, workers=1, progress=False)
    tables = load(tmp_path, config)
    lengths = tables.episodes.sort_values("episode")["length"].to_numpy()
    expected = np.concatenate([np.arange(n) for n in lengths])
    assert tables.states["step"].to_numpy().tolist() == expected.tolist()


def test_a_subsample_keeps_each_states_own_step(tmp_path, tiny):
    full = tiny(record_steps=True)
    small = tiny(record_steps=True, states_per_batch=50)
    for config in (full, small):
        engine.run_config(config, [4], root=tmp_path, workers=1, progress=False)
    a, b = (load(tmp_path, c).states for c in (full, small))
    columns = [*state_columns(a), "step"]
    merged = b[columns].merge(a[columns], how="left", indicator=True)
    assert len(b) == 100 and (merged["_merge"] == "both").all()


def test_min_step_measures_only_the_states_from_step_t(tmp_path, tiny):
    config = tiny(record_steps=True)
    late = CoverageConfig(**{**PER_BATCH.__dict__, "min_step": 5})
    engine.run_config(config, [1], coverage=late, root=tmp_path, workers=1, progress=False)
    tables = load(tmp_path, config, late)
    states = tables.states[tables.states["step"] >= 5]
    tracker = CoverageTracker(late.cell_size, mode="per-batch", seed=1,
                              max_embedded=late.per_batch_fit_states)
    for _, g in states.groupby("episode", sort=True):
        tracker.add_batch(g[state_columns(states)].to_numpy(np.float64))
    assert tables.coverage["apc"].iloc[-1] == tracker.apc
    assert late.hash != PER_BATCH.hash and PER_BATCH.hash == CoverageConfig(
        **{**PER_BATCH.__dict__, "min_step": 0}).hash


def test_min_step_without_recorded_steps_is_refused(tmp_path, tiny):
    late = CoverageConfig(**{**PER_BATCH.__dict__, "min_step": 5})
    with pytest.raises(ValueError, match="record_steps=True"):
        engine.run_config(tiny(), [0], coverage=late, root=tmp_path, workers=1, progress=False)
    with pytest.raises(ValueError, match="min_step"):
        CoverageConfig(min_step=-1)


def test_the_default_setting_reproduces_the_per_batch_pass_and_cells_reuse_its_fits(tmp_path, tiny):
    configs = {m: tiny(m, states_per_batch=120) for m in ("coverage", "baseline")}
    cover = CoverageConfig(**{**PER_BATCH.__dict__, "per_batch_fit_states": 60})
    wide = CoverageConfig(**{**cover.__dict__, "cell_size": 4.0})
    for c in configs.values():
        for measure in (cover, wide):
            engine.run_config(c, [0, 1], coverage=measure, root=tmp_path, workers=1,
                              progress=False)
    settings = (Setting("ours", fit_states=60, cell_sizes=(2.0, 4.0)),
                Setting("perplexity 10", perplexity=10.0, fit_states=60))
    grid = setting_sensitivity(tmp_path, configs, [0, 1], settings, workers=1, progress=False)
    assert len(grid) == 2 * 2 * 3
    for method, c in configs.items():
        for measure in (cover, wide):
            final = load(tmp_path, c, measure).coverage.groupby("seed")["apc"].last()
            ours = grid[(grid["method"] == method) & (grid["setting"] == "ours")
                        & (grid["cell_size"] == measure.cell_size)].set_index("seed")["apc"]
            assert ours.to_dict() == final.to_dict()
    other = grid[grid["setting"] == "perplexity 10"]["apc"].to_numpy()
    assert not np.array_equal(other, grid[(grid["setting"] == "ours")
                                          & (grid["cell_size"] == 2.0)]["apc"].to_numpy())
    again = setting_sensitivity(tmp_path, configs, [0, 1], settings, workers=1, progress=False)
    pd.testing.assert_frame_equal(grid, again)  # read back from the cache, the same values


def test_the_agent_lattice_counts_cells_of_late_states_and_zero_for_none():
    states = pd.DataFrame({"seed": [0, 0, 0, 1], "episode": 1, "s0": [0.0, 0.05, 0.3, 0.0],
                           "s1": 0.0, "s2": 0.0, "s3": 0.0, "q_first_action": 0.0,
                           "step": [0, 20, 25, 3]})
    unit = np.array([0.24, 1.0, 0.02, 1.0])
    cells = agent_lattice(states, unit, 20, factors=(1.0, 2.0))
    assert cells.loc[0, 1.0] == 2 and cells.loc[0, 2.0] == 1  # 0.05 and 0.3: 2 cells, then 1
    assert cells.loc[1, 1.0] == 0
    with pytest.raises(ValueError, match="record_steps"):
        agent_lattice(states.drop(columns="step"), unit, 20)
