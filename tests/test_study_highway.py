"""The highway study (`replication.studies.highway`): highway-env's recipe, its greedy halves."""

import numpy as np
import pandas as pd
import pytest

from replication.analysis.endpoints import greedy_halves
from replication.experiment.config import TrainConfig
from replication.experiment.paths import FIGURES
from replication.studies import highway, publish, study_spec
from replication.studies.spec import Evidence

STUDY = study_spec("highway")


def test_an_early_window_past_the_run_is_refused_by_value():
    with pytest.raises(ValueError, match="early_episodes=300 must lie in"):
        STUDY.scaled({"early_episodes": 300})


def test_the_runs_are_highways_recipe_with_steps_recorded_and_greedy_checkpoints():
    config = STUDY.settings.train_config("coverage")
    default = TrainConfig.default("highway", "coverage")
    assert config.dqn == default.dqn and config.starts == default.starts
    assert (config.env_id, config.episodes, config.k) == ("highway-fast-v0", 300, 50)
    assert config.record_steps and config.eval_every == 50 and config.eval_episodes == 10
    maps = STUDY.settings.balanced_maps()
    assert [m.reference_seed for m in maps] == [0, 1, 2]
    assert all(m.reference == "pooled" and m.pooled_methods == highway.METHODS for m in maps)
    assert STUDY.settings.coverage().min_step == highway.MIN_STEP == 10


def test_greedy_halves_split_the_fresh_episodes_at_early_episodes():
    greedy = pd.DataFrame({"seed": [1] * 8, "episode": [50, 50, 100, 100, 150, 150, 200, 200],
                           "eval": [0, 1] * 4, "return": [99.0, 1, 99, 3, 99, 5, 99, 7]})
    halves = greedy_halves(greedy, 1, early=100)
    assert halves.loc[1].tolist() == [2.0, 6.0]  # (1 + 3) / 2 early, (5 + 7) / 2 late: no 99
    with pytest.raises(ValueError, match="no fresh episodes"):
        greedy_halves(greedy, 2, early=100)


def test_the_plain_sentences_name_each_endpoint_then_its_verdict():
    g = np.random.default_rng(7)
    settings = STUDY.scaled({"runs": 12, "permutations": 2000, "resamples": 500})
    seeds = list(settings.seeds)
    per_seed = {m: pd.DataFrame({e.key: 100 + shift + g.normal(0, 5, 12) for e in STUDY.endpoints},
                                index=pd.Index(seeds, name="seed"))
                for m, shift in (("baseline", 0.0), ("coverage", 20.0), ("uniform", 20.0))}
    done = publish.report(Evidence(STUDY, settings, per_seed, {}, {}))
    said = done.texts["plain"]
    assert "holds here on both measures" in said
    assert "the RRT adds no coverage we could show" in said
    for key in ("reward", "greedy_best", "greedy_early", "greedy_late"):
        name = STUDY.endpoint(key).name.format(**{"last": 100, "early_window": "1-150",
                                                   "late_window": "151-300"})
        assert f"{name}: " in said
    assert f"from step {highway.MIN_STEP}: " in said and "balanced maps: " in said
    assert done.texts["table"].count("\n| highway: ") == len(done.rows)


def test_the_committed_balanced_maps_are_the_fixed_map_seeds():
    maps = pd.read_csv(FIGURES / "studies/highway/balanced.csv")
    assert sorted(maps["map"].unique()) == list(STUDY.settings.map_seeds)


def test_the_fifth_studys_committed_power_table_is_what_the_code_computes():
    from replication.studies import highway_budget

    first = pd.read_csv(FIGURES / "studies/highway/per_seed.csv")
    table = highway_budget.power_markdown(highway_budget.power_rows(first, 50),
                                          "figures/studies/highway/per_seed.csv")
    assert (FIGURES / "studies/highway_budget/power.md").read_text() == table
    assert "201 seeds per method would reach it" in table  # the target is said to be missed


def test_the_fifth_study_trains_highway_envs_recipe_on_its_step_budget():
    from replication.studies import highway_budget

    study = study_spec("highway_budget")
    config = study.settings.train_config("coverage")
    assert config.env_steps == highway_budget.BUDGET == 20_000 and config.k_steps == 2000
    assert config.dqn == TrainConfig.default("highway", "coverage").dqn
    assert config.eval_every == 0 and config.eval_every_steps == 2000
    assert study.interval == "studentized"
    assert set(study.non_inferiority) == {"reward", "greedy_best", "greedy_auc"}


def test_non_inferiority_needs_the_lower_end_above_minus_the_margin():
    from replication.analysis import stats

    g = np.random.default_rng(2)
    control = 100 + g.normal(0, 5, 50)
    assert stats.non_inferiority(control - 2 + g.normal(0, 1, 50), control, 10, 0.05, 3)["shown"]
    assert not stats.non_inferiority(control - 15 + g.normal(0, 1, 50), control, 10, 0.05,
                                     3)["shown"]
    assert stats.non_inferiority_power(1.0, 0.5, 50, 0.05) > stats.non_inferiority_power(
        1.0, 0.5, 10, 0.05)


def test_the_papers_own_measure_is_a_secondary_row_read_when_its_file_exists(tmp_path):
    import shutil

    from replication.studies import evidence as files

    committed = files.folder(FIGURES, STUDY)
    copy = tmp_path / "studies" / STUDY.name
    shutil.copytree(committed, copy)
    (copy / "all_states.csv").unlink(missing_ok=True)
    read = files.read(tmp_path, STUDY)  # written after the results: a folder without it reads
    assert read.frames["all_states"] is None and "secondary" not in publish.report(read).texts
    g = np.random.default_rng(3)
    seeds = list(read.settings.seeds)
    frame = pd.DataFrame([{"method": m, "seed": s, "apc": 50 + shift + g.normal()}
                          for m, shift in (("baseline", 0), ("coverage", 5), ("uniform", 5))
                          for s in seeds])
    frame.to_csv(copy / "all_states.csv", index=False)
    text = publish.report(files.read(tmp_path, STUDY)).texts["secondary"]
    assert text.count("| APC, per-batch t-SNE fits of every stored state") == 3
    assert "Secondary and exploratory: added after the study's results" in text
