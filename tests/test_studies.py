"""Every registered study, by one path: declared before its runs, its committed evidence rebuilt
byte for byte, its runs at the code's config hashes, its notebook a thin caller; and a toy study
registered here, run, published and verified at tiny scale, to show that a new study is one
module."""

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from replication.analysis import effects, stats
from replication.analysis.learners import TUNING_SEEDS
from replication.analysis.report import last_returns
from replication.experiment.config import CoverageConfig, TrainConfig
from replication.experiment.paths import FIGURES, NOTEBOOKS
from replication.studies import (Endpoint, Evidence, Parameter, Study, register_study,
                                 studies, study_of_notebook, study_spec, unregister_study)
from replication.studies import evidence as files
from replication.studies import publish, render, rows
from replication.studies.cartpole import EXPLORATORY_SEEDS
from replication.tools.notebook import _literal_defaults, _parameters_cell

REGISTERED = studies()


def test_the_three_studies_are_registered_each_with_its_notebook():
    assert REGISTERED[:3] == ("cartpole", "agent_coverage", "highway")
    for name in REGISTERED:
        study = study_spec(name)
        assert (NOTEBOOKS / f"{study.notebook}.ipynb").exists()
        assert study_of_notebook(study.notebook) is study
    with pytest.raises(ValueError, match="unknown study 'nope': choose one of"):
        study_spec("nope")


def test_no_two_studies_share_a_seed_nor_with_the_exploratory_and_tuning_seeds():
    from replication.studies import tuning

    used = set(EXPLORATORY_SEEDS) | set(TUNING_SEEDS) | set(range(10))  # 02_highway: 0-9
    used |= set(tuning.TUNING_SEEDS)  # the fourth study's learner
    for name in REGISTERED:
        seeds = set(study_spec(name).seeds)
        assert not seeds & used, name
        used |= seeds


@pytest.mark.parametrize("name", REGISTERED)
def test_the_fixed_settings_are_confirmatory_and_a_smaller_scale_is_not(name):
    study = study_spec(name)
    assert study.is_fixed(study.settings) and study.is_fixed(study.scaled({}))
    smaller = study.scaled({"runs": 10, **({"sensitivity_seeds": 10}
                                          if hasattr(study.settings, "sensitivity_seeds") else {})})
    assert not study.is_fixed(smaller) and smaller.seeds == study.seeds[:10]


@pytest.mark.parametrize("name", REGISTERED)
def test_the_notebooks_defaults_are_the_study_as_fixed(name):
    study = study_spec(name)
    defaults = _literal_defaults(_parameters_cell(study.notebook))
    assert study.scaled(defaults) == study.settings
    knobs = {p.name for p in study.parameters}
    assert knobs <= set(defaults), f"{study.notebook} lacks parameters {knobs - set(defaults)}"


@pytest.mark.parametrize("name", REGISTERED)
def test_the_notebook_names_its_study_and_redefines_no_endpoint_seed_or_paper_number(name):
    study = study_spec(name)
    cells = json.loads((NOTEBOOKS / f"{study.notebook}.ipynb").read_text())["cells"]
    code = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    assert f'study_spec("{name}")' in code
    for e in study.endpoints:
        assert f'"{e.key}"' not in code and f"'{e.key}'" not in code
    assert f"range({study.seeds[0]}" not in code and "19.5" not in code and "42.3" not in code
    assert "def " not in code and "class " not in code


@pytest.mark.parametrize("name", REGISTERED)
def test_the_committed_texts_are_rebuilt_from_the_committed_evidence_byte_for_byte(name):
    study = study_spec(name)
    where = files.folder(FIGURES, study)
    if not (where / "per_seed.csv").exists():
        pytest.skip(f"study {name!r} has no committed results yet")
    done = publish.rebuild(FIGURES, study)
    assert set(done.texts) >= {"table", "plain"}
    for text, content in done.texts.items():
        assert content == (where / f"{text}.md").read_text(), text
    committed = json.loads((where / "rows.json").read_text())
    assert committed["rows"] == effects.as_dicts(done.rows)
    fields = {f.name for f in dataclasses.fields(effects.Effect)}
    assert all(set(r) == fields for r in committed["rows"])


@pytest.mark.parametrize("name", REGISTERED)
def test_the_committed_runs_are_the_study_as_fixed_at_the_codes_config_hashes(name):
    study = study_spec(name)
    where = files.folder(FIGURES, study)
    if not (where / "per_seed.csv").exists():
        pytest.skip(f"study {name!r} has no committed results yet")
    committed = json.loads((where / "rows.json").read_text())
    assert committed["confirmatory"] and all(r["confirmatory"] for r in committed["rows"])
    assert committed["train_config_hashes"] == {m: study.settings.train_config(m).hash
                                                for m in study.methods}
    evidence = files.read(FIGURES, study)
    assert study.is_fixed(evidence.settings)
    for method in study.methods:
        assert list(evidence.per_seed[method].index) == list(study.seeds)
    assert evidence.provenance["git_dirty"] is False  # from a clean commit


def synthetic(study: Study, n: int, effect: float, seed: int = 5) -> Evidence:
    """`study`'s evidence at its first `n` seeds, invented: every method but the baseline
    `effect` higher on every endpoint (the first study's balanced maps likewise)."""
    g = np.random.default_rng(seed)
    settings = study.scaled({"runs": n, "permutations": 2000, "resamples": 500,
                             **({"map_seeds": 2} if hasattr(study.settings, "map_seeds") else {}),
                             **({"sensitivity_seeds": n}
                                if hasattr(study.settings, "sensitivity_seeds") else {})})
    seeds = list(settings.seeds)
    shift = {m: 0.0 if m == "baseline" else effect for m in study.methods}
    per_seed = {m: pd.DataFrame({e.key: 100 + shift[m] + g.normal(0, 5, n)
                                 for e in study.endpoints}, index=pd.Index(seeds, name="seed"))
                for m in study.methods}
    for frame in per_seed.values():  # the extra columns (the first study's censoring): as if
        for column in study.extra_columns:  # every run reached the level at step 1000
            frame[column] = True if column == "solved" else 1000
    maps = {m: pd.DataFrame(0.3 + shift[m] / 100 + g.normal(0, 0.02, (2, n)), columns=seeds)
            for m in study.methods}
    frames = {"balanced": {pair: {m: maps[m] for m in pair} for pair in study.comparisons}}
    return Evidence(study, settings, per_seed, frames, {})


@pytest.mark.parametrize("name", REGISTERED)
def test_rows_are_every_endpoint_times_every_comparison_holm_within_families(name):
    study = study_spec(name)
    found = rows.rows(synthetic(study, 12, 20.0))
    assert [(r.endpoint, (r.method, r.control)) for r in found] == [
        (e.key, pair) for e in study.endpoints for pair in study.comparisons]
    for family in study.families:
        members = [r for r in found if r.family == family]
        assert members and [r.p_holm for r in members] == pytest.approx(
            list(stats.holm([r.p for r in members])))
    assert all(r.study == name and not r.confirmatory for r in found)
    compared = {(r.endpoint, r.method, r.control) for r in found if r.paper is not None}
    assert compared == {(e.key, *study.paper_comparison) for e in study.endpoints
                        if e.paper is not None and e.key not in study.not_compared}


@pytest.mark.parametrize("name", REGISTERED)
def test_every_text_of_another_scale_begins_with_smoke_scale_not_evidence(name):
    study = study_spec(name)
    evidence = synthetic(study, 12, 20.0)
    if "sensitivity" in [f.name for f in study.evidence if f.read]:
        evidence.frames["sensitivity"] = _sensitivity(evidence)
    if name == "policy_coverage":
        evidence.frames.update(_policy_frames(evidence))
    done = publish.report(evidence)
    for text in done.texts.values():
        assert text.startswith("**Smoke scale, not evidence**"), text[:80]
        assert "episodes" not in text.split("\n")[0] or "(fixed:" in text.split("\n")[0]
    assert done.smoke


def _sensitivity(evidence: Evidence) -> pd.DataFrame:
    g = np.random.default_rng(0)
    return pd.DataFrame([{"method": m, "seed": s, "setting": "ours", "cell_size": 2.0,
                          "apc": 0.3 + g.normal(0, 0.01)}
                         for m in ("coverage", "baseline") for s in evidence.settings.seeds])


def _policy_frames(evidence: Evidence) -> dict[str, pd.DataFrame]:
    from replication.studies.policy_coverage import CELL_SIZES, RRT_GRID

    g, seeds = np.random.default_rng(0), list(evidence.settings.seeds)
    curve = pd.DataFrame([{"method": m, "seed": s, "T": t, "states": 100,
                           "cells": 50 + g.integers(0, 9), "r_x": 0.5, "r_theta": 0.2}
                          for m in evidence.study.methods for s in seeds for t in (0, 20)])
    grid = pd.DataFrame([{"rrt_step": a, "epsilon_decay": b, "seed": s, "apc": 60 + g.normal(),
                          "agent_lattice": 80 + g.normal()} for a, b in RRT_GRID for s in seeds])
    cells = pd.DataFrame([{"method": m, "cell_size": c, "seed": s, "apc": 50 + g.normal()}
                          for m in evidence.study.methods for c in CELL_SIZES for s in seeds])
    return {"t_curve": curve, "rrt_grid": grid, "cells": cells}


def test_window_labels_follow_the_real_episode_counts():
    study = study_spec("highway")
    evidence = synthetic(study, 10, 0.0)
    short = dataclasses.replace(evidence, settings=dataclasses.replace(
        evidence.settings, episodes=40, last=100, early_episodes=20, eval_every=10))
    assert render.name_of("reward", short) == "training return, last 40 episodes (the paper's metric)"
    assert "episodes 1-40 higher" in render.name_of("reward", short, "question")
    assert render.name_of("greedy_late", short).endswith("episodes 21-40")


# ----------------------------------------------------------------------------- a toy study


@dataclasses.dataclass(frozen=True)
class ToySettings:
    """A CartPole study of one endpoint at the tests' scale."""

    seeds: tuple[int, ...] = tuple(range(9000, 9010))
    episodes: int = 20
    k: int = 10
    last: int = 10
    permutations: int = 500
    resamples: int = 200
    stat_seed: int = 0

    def train_config(self, method: str) -> TrainConfig:
        from replication.dqn import DQNConfig

        return TrainConfig(method=method, episodes=self.episodes, k=self.k, states_per_batch=100,
                           eval_every=0, dqn=DQNConfig(learning_starts=50, buffer_size=1000,
                                                       exploration_steps=300))

    def coverage(self) -> CoverageConfig:
        return CoverageConfig(cell_size=2.0, modes=("per-batch",), per_batch_fit_states=50,
                              embedding_seeds=())


def _toy_reward(measured, method):
    return last_returns(measured.runs[method].episodes, measured.settings.last)


def _toy_plain(found, equivalence, evidence):
    return "; ".join(f"{r.method} vs {r.control}: {render.said(r)}" for r in found) + "\n"


TOY = Study(name="toy", title="a toy study", question="Is the toy's reward higher?",
            seeds=ToySettings().seeds, methods=("baseline", "uniform"),
            comparisons=(("uniform", "baseline"),), families={"reward": "toy reward"},
            endpoints=(Endpoint("reward", "reward", "training return, last {last} episodes",
                                "Is it higher?", "return", value=_toy_reward),),
            settings=ToySettings(), learner="a tiny DQN", env="CartPole-v1",
            how=lambda found, evidence: f"{found[0].seeds} seeds, paired.", plain=_toy_plain,
            notebook="toy", parameters=(Parameter("runs", tiny=10, minimum=10),))


@pytest.fixture
def toy():
    register_study(TOY)
    yield TOY
    unregister_study("toy")


def test_a_new_study_is_one_module_run_published_rebuilt_and_verified(toy, tmp_path, capsys):
    from replication.studies.run import run
    from replication.tools import verify

    assert "toy" in studies() and study_of_notebook("toy") is toy
    measured = run(toy, toy.settings, tmp_path / "runs", workers=1, progress=False)
    done = publish.publish(measured, tmp_path / "figures", {"runs": 10})
    where = files.folder(tmp_path / "figures", toy)
    assert {p.name for p in where.iterdir()} >= {"per_seed.csv", "per_seed.json", "table.md",
                                                 "plain.md", "rows.json"}
    assert done.texts["table"].startswith("| claim | endpoint |")  # at its fixed settings
    assert "toy reward" in done.texts["table"] and not done.smoke
    assert publish.rebuild(tmp_path / "figures", toy).texts == done.texts
    assert verify.main(["--study", "toy", "--figures", str(tmp_path / "figures"),
                        "--workers", "1", "--seeds", "9001,9003"]) == 0
    said = capsys.readouterr().out
    assert "table.md identical" in said and "identical on this machine: 4 per-seed values" in said


def test_a_study_that_compares_a_method_it_does_not_train_is_refused():
    with pytest.raises(ValueError, match=r"compares \['coverage'\], which it does not train"):
        dataclasses.replace(TOY, comparisons=(("coverage", "baseline"),))
    with pytest.raises(ValueError, match="families"):
        dataclasses.replace(TOY, families={"apc": "x"})
    with pytest.raises(ValueError, match="registered already"):
        register_study(study_spec("cartpole"))


def test_a_study_run_in_small_chunks_gives_the_values_of_one_chunk_per_worker(toy, tmp_path):
    from replication.studies.run import per_seed, run

    whole = per_seed(run(toy, toy.settings, tmp_path / "a", workers=1, progress=False))
    chunked = per_seed(run(toy, toy.settings, tmp_path / "b", workers=2, progress=False,
                           chunk_size=3))
    for method in toy.methods:
        assert whole[method].to_numpy().tobytes() == chunked[method].to_numpy().tobytes()
    with pytest.raises(ValueError, match="chunk_size must be a positive number of runs, got 0"):
        run(toy, toy.settings, tmp_path / "c", workers=1, progress=False, chunk_size=0)
