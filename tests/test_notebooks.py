"""Every notebook executed through papermill at reduced scale, into a temporary folder."""

import json
from pathlib import Path

import numpy as np
import papermill
import pytest
from papermill.exceptions import PapermillExecutionError

from replication.studies import evidence as files
from replication.studies import study_of_notebook
from replication.studies.publish import rebuild
from replication.tools.notebook import (QUICK_DIRS, QUICK_ENV, SCALE, SMALLEST, _bound,
                                        _parameters_cell, check_parameters, quick_parameters,
                                        rules, scale_values, smallest)
from replication.experiment.paths import NOTEBOOKS
from replication.tools import verify
from replication.tools.reproduce import KERNEL, notebooks, plan

ALL = notebooks()
# Tiny parameters per notebook: the smoke scale of `make reproduce QUICK=1`, or smaller.
def tiny(stem: str) -> dict:
    """The notebook's test values, declared beside its parameters (``tiny``)."""
    return scale_values(stem, "tiny")


# Artifacts each notebook must produce (relative to the temporary data / figures folders).
EXPECTED = {
    "00_apc": ["figures/apc_examples.png", "figures/apc_random_policy.png",
               "figures/apc_reference_map.png", "data/summaries/apc/apc_random_policy.json"],
    "01_cartpole": ["figures/cartpole_fig1_baseline_embeddings.png",
                    "figures/cartpole_fig2_coverage_embeddings.png",
                    "figures/cartpole_fig3_apc_reward.png", "figures/cartpole_heldout_grid.png",
                    "figures/cartpole_sensitivity_cell_size.png", "figures/cartpole_headline.md",
                    "data/summaries/cartpole/headline.json", "data/summaries/cartpole/heldout.json",
                    "data/summaries/cartpole/sensitivity.json",
                    "data/summaries/cartpole/fit_size.json", "data/summaries/cartpole/outside.json",
                    "figures/cartpole_start_distributions.png",
                    "figures/cartpole_fit_size_sensitivity.png", "figures/cartpole_greedy.md",
                    "data/summaries/cartpole/greedy.json"],
    "02_highway": ["figures/highway_fig4_layout.png", "figures/highway_fig5_apc_reward.png",
                   "figures/highway_headline.md", "data/summaries/highway/headline.json",
                   "figures/highway_start_distributions.png",
                   "data/summaries/highway/outside.json"],
    "03_learners": ["figures/learners_forest.png", "figures/learners_greedy_curves.png",
                    "figures/learners_effects.md", "figures/learners_solved.md",
                    "figures/learners_verdict.md", "data/summaries/learners/search.json",
                    "data/summaries/learners/effects.json", "data/summaries/learners/solved.json"],
    "04_beyond": ["figures/beyond_headline.md", "figures/beyond_verdict.md",
                  "figures/beyond_mountaincar_apc_reward.png", "figures/beyond_acrobot_apc_reward.png",
                  "figures/beyond_greedy_curves.png", "figures/dessca_cost.md",
                  "figures/beyond_learned.md", "figures/beyond_starts.md",
                  "figures/beyond_mountaincar_start_distributions.png",
                  "data/summaries/beyond/learned.json", "data/summaries/beyond/dessca_cost.json",
                  "data/summaries/beyond/mountaincar.json", "data/summaries/beyond/acrobot.json"],
    "05_verdict": ["figures/studies/cartpole/" + f for f in (
        "table.md", "summary.md", "plain.md", "rows.json", "per_seed.csv", "per_seed.json",
        "balanced.csv", "censoring.csv", "verdict.png", "verdict.json", "time_to_475.png")]
    + ["data/summaries/studies/cartpole/lattice.json"],
    "06_agent_coverage": ["figures/studies/agent_coverage/" + f for f in (
        "table.md", "plain.md", "rows.json", "power.md", "per_seed.csv", "lattice.csv",
        "sensitivity.csv", "sensitivity.md", "verdict.png", "profiles.png")]
    + ["data/summaries/studies/agent_coverage/" + f for f in ("sensitivity.json", "field.json")],
    "07_highway_verdict": ["figures/studies/highway/" + f for f in (
        "table.md", "plain.md", "rows.json", "per_seed.csv", "balanced.csv", "all_states.csv",
        "secondary.md", "verdict.png", "apc_reward.png", "greedy.png", "profiles.png")],
    "08_policy_coverage": ["figures/studies/policy_coverage/" + f for f in (
        "table.md", "plain.md", "answer.md", "rows.json", "power.md", "per_seed.csv",
        "held_out.csv", "t_curve.csv", "t_curve.md", "rrt_grid.csv", "rrt_grid.md", "cells.csv",
        "cells.md", "field.md", "verdict.png", "held_out.png", "t_curve.png",
        "free_parameters.png", "profiles.png")]
    + ["data/summaries/studies/policy_coverage/field.json"],
    "09_highway_budget": ["figures/studies/highway_budget/" + f for f in (
        "table.md", "plain.md", "rows.json", "power.md", "per_seed.csv", "balanced.csv",
        "field.md", "verdict.png", "apc_reward.png", "greedy.png", "profiles.png")]
    + ["data/summaries/studies/highway_budget/field.json"],
}


def scale_of_the_tests(stem: str, folder: Path) -> dict:
    """The notebook's parameters at the tests' scale, its outputs under `folder`
    (what ``reproduce --tiny --into folder`` passes it)."""
    return plan("tiny", folder).parameters[stem]


def execute(notebook: Path, tmp_path: Path, **parameters) -> Path:
    out = tmp_path / "executed.ipynb"
    parameters = {**scale_of_the_tests(notebook.stem, tmp_path), **parameters}
    papermill.execute_notebook(str(notebook), str(out), parameters=parameters,
                               kernel_name=KERNEL, cwd=str(NOTEBOOKS), progress_bar=False)
    return out


def test_every_notebook_has_tiny_parameters():
    assert ALL, "no notebooks found"
    assert {p.stem for p in ALL} <= set(quick_parameters()) & set(EXPECTED)
    assert all(tiny(p.stem) and scale_values(p.stem, "quick") for p in ALL)


@pytest.mark.parametrize("notebook", ALL, ids=[p.stem for p in ALL])
def test_notebook_runs_and_writes_only_into_its_folders(notebook, tiny_runs):
    tmp_path, untouched = tiny_runs(notebook.stem)
    figures = sorted((tmp_path / "figures").rglob("*.png"))
    assert figures, "the notebook wrote no figure"
    for png in figures:
        assert png.stat().st_size > 1000
        assert png.with_suffix(".pdf").exists()
        sidecar = json.loads(png.with_suffix(".json").read_text())
        assert {"git_commit", "versions", "notebook"} <= set(sidecar)
    results = list((tmp_path / "data").rglob("*.json"))
    assert results, "the notebook wrote no result file"
    for path in results:
        text = path.read_text()
        assert "NaN" not in text and "Infinity" not in text
    for relative in EXPECTED[notebook.stem]:
        assert (tmp_path / relative).exists(), relative
    if notebook.stem in ("01_cartpole", "02_highway"):
        env = "cartpole" if notebook.stem == "01_cartpole" else "highway"
        headline = json.loads((tmp_path / f"data/summaries/{env}/headline.json").read_text())
        rows = [r for mode_rows in headline["rows"].values() for r in mode_rows]
        assert rows and all(np.isfinite([r["estimate"], r["low"], r["high"]]).all() for r in rows)
        assert {(r["method"], r["control"]) for r in rows} >= {("coverage", "uniform")}
        assert all(r["pairing"] == "paired" for r in rows)
    study = study_of_notebook(notebook.stem)
    if study is not None:  # every text rebuilt from the evidence it wrote, a sample verified
        where = files.folder(tmp_path / "figures", study)
        for name, text in rebuild(tmp_path / "figures", study).texts.items():
            assert text == (where / f"{name}.md").read_text(), name
            assert text.startswith("**Smoke scale, not evidence**"), name
        assert verify.main(["--study", study.name, "--figures", str(tmp_path / "figures"),
                            "--workers", "1", "--seeds", ",".join(map(str, study.seeds[:2]))]) == 0
    assert untouched, "the notebook wrote into the committed figures/ or data/"


@pytest.mark.parametrize("notebook", ALL, ids=[p.stem for p in ALL])
def test_the_smallest_mode_puts_every_scale_parameter_at_its_minimum(notebook, monkeypatch):
    stem = notebook.stem
    monkeypatch.setenv(QUICK_ENV, SMALLEST)
    values = guarded(stem)
    scale = {n: r for n, r in rules(stem).items() if n in SCALE and r.minimum is not None}
    assert scale, "the notebook declares no scale parameter with a minimum"
    assert {n: values[n] for n in scale} == {n: _bound(r.minimum, values) for n, r in scale.items()}
    assert {k: values[k] for k in QUICK_DIRS} == QUICK_DIRS  # the smoke folders
    unscaled = {k: v for k, v in tiny(stem).items() if k not in SCALE}
    assert {k: values[k] for k in unscaled} == unscaled  # the tests' other values
    monkeypatch.setenv(QUICK_ENV, "1")
    assert {n: guarded(stem)[n] for n in scale} != {n: values[n] for n in scale}


def guarded(stem: str, **injected) -> dict:
    """The notebook's guard (`check_parameters`, as its cell after the parameters calls it) on
    its own parameters cell with `injected` as papermill injects them, without a kernel."""
    from papermill.translators import translate_parameters

    own = _parameters_cell(stem)
    cell = translate_parameters("python", "python", injected, "Parameters")
    namespace: dict = {}
    exec(own + "\n" + cell, namespace)  # noqa: S102 -- the notebook's own literal cell
    return check_parameters(namespace, history=[own, cell, "check"], notebook=stem)


def below_minimum(stem: str, folder: Path) -> tuple[str, dict]:
    """A scale parameter's name and the smallest accepted scale (outputs under `folder`) with it
    one below its minimum."""
    name, rule = next((n, r) for n, r in rules(stem).items()
                      if n in SCALE and isinstance(r.minimum, int))
    low = smallest(stem, scale_of_the_tests(stem, folder))
    return name, {**low, name: rule.minimum - 1}


@pytest.mark.parametrize("notebook", ALL, ids=[p.stem for p in ALL])
def test_every_notebook_runs_its_guard_right_after_its_parameters_cell(notebook):
    cells = [c for c in json.loads(notebook.read_text())["cells"] if c["cell_type"] == "code"]
    at = next(i for i, c in enumerate(cells) if "parameters" in c["metadata"].get("tags", []))
    guard = "".join(cells[at + 1]["source"])
    assert f'check_parameters(globals(), notebook="{notebook.stem}")' in guard


@pytest.mark.parametrize("notebook", ALL, ids=[p.stem for p in ALL])
def test_a_scale_below_its_minimum_and_an_unknown_parameter_are_refused_by_name(notebook,
                                                                              tmp_path):
    stem = notebook.stem
    name, low = below_minimum(stem, tmp_path)
    with pytest.raises(ValueError, match=f"{name}=.* below its minimum"):
        guarded(stem, **low)
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['no_such_parameter'\]"):
        guarded(stem, no_such_parameter=3)
    assert guarded(stem, **smallest(stem, tiny(stem)))  # the smallest accepted scale passes


def test_in_a_kernel_the_guard_stops_a_notebook_before_anything_runs(tmp_path):
    """The guard as papermill meets it (the first training notebook): a refused parameter fails
    the cell after the parameters cell, and no store is created."""
    notebook = NOTEBOOKS / "01_cartpole.ipynb"
    name, low = below_minimum(notebook.stem, tmp_path)
    with pytest.raises(PapermillExecutionError, match=f"{name}=.* below its minimum"):
        execute(notebook, tmp_path, **low)
    with pytest.raises(PapermillExecutionError, match="no_such_parameter"):
        execute(notebook, tmp_path, no_such_parameter=3)
    assert not (tmp_path / "data" / "runs").exists()


def test_committed_notebooks_are_stripped():
    for path in ALL:
        nb = json.loads(path.read_text())
        for cell in nb["cells"]:
            if cell["cell_type"] == "code":
                assert cell["outputs"] == [] and cell["execution_count"] is None, path.name
        tagged = [c for c in nb["cells"] if "parameters" in c.get("metadata", {}).get("tags", [])]
        assert len(tagged) == 1, f"{path.name} needs exactly one cell tagged 'parameters'"
