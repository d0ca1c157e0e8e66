"""`make verify` (`replication.tools.verify`) and the evidence it reads
(`replication.studies.evidence`): every study's committed texts rebuilt from its files, and a
retrained sample compared with them bitwise."""

import json
import shutil

import pandas as pd
import pytest

from replication.experiment.paths import REPO
from replication.studies import evidence as files
from replication.studies import study_spec
from replication.studies.publish import publish
from replication.studies.run import run
from replication.tools import verify
from replication.tools.notebook import scale_values

STUDY = study_spec("cartpole")
TINY = {**scale_values("05_verdict", "quick"), **scale_values("05_verdict", "tiny")}


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    """The first study's evidence and texts at the tests' scale, as notebook 05 writes them."""
    root, out = tmp_path_factory.mktemp("store"), tmp_path_factory.mktemp("figures")
    measured = run(STUDY, STUDY.scaled(TINY), root, workers=1, progress=False)
    publish(measured, out, TINY)
    return out


def test_evidence_read_back_is_the_evidence_written_at_its_settings(figures):
    back = files.read(figures, STUDY)
    assert set(back.per_seed) == {"baseline", "coverage", "uniform"}
    assert back.settings == STUDY.scaled(TINY) and not STUDY.is_fixed(back.settings)


def test_a_sample_retrained_from_an_empty_store_is_identical(figures, capsys):
    assert verify.main(["--study", "cartpole", "--figures", str(figures), "--workers", "1",
                        "--seeds", "101,103"]) == 0
    said = capsys.readouterr().out
    assert "table.md identical" in said and "identical on this machine" in said
    assert "cartpole: identical" in said


def test_a_committed_value_that_differs_is_named_and_fails(figures, tmp_path, capsys):
    changed = tmp_path / "figures"
    shutil.copytree(figures, changed)
    path = files.folder(changed, STUDY) / "per_seed.csv"
    frame = pd.read_csv(path)
    at = (frame["method"] == "coverage") & (frame["seed"] == 101)
    frame.loc[at, "reward"] = frame.loc[at, "reward"] + 1e-9
    frame.to_csv(path, index=False, lineterminator="\n")
    assert verify.main(["--study", "cartpole", "--figures", str(changed), "--workers", "1",
                        "--seeds", "101"]) == 1
    said = capsys.readouterr().out
    # a change below the table's rounding: the table still reads the same, the bits do not
    assert "table.md identical" in said
    assert "not bitwise" in said and "coverage seed 101 reward" in said and "Mann-Whitney" in said


def test_a_committed_table_that_its_evidence_does_not_give_fails(figures, tmp_path, capsys):
    changed = tmp_path / "figures"
    shutil.copytree(figures, changed)
    table = files.folder(changed, STUDY) / "table.md"
    table.write_text(table.read_text().replace("sign", "sigh", 1))
    assert verify.main(["--study", "cartpole", "--figures", str(changed), "--workers", "1",
                        "--seeds", "101"]) == 1
    assert "table.md DIFFERS" in capsys.readouterr().out


def test_a_study_without_committed_results_is_said_and_skipped(figures, capsys):
    assert verify.main(["--figures", str(figures), "--workers", "1", "--sample", "1"]) == 0
    said = capsys.readouterr().out
    assert "agent_coverage: no committed results yet" in said and "cartpole: identical" in said


def test_the_sample_is_drawn_from_its_own_stream_within_the_study():
    seeds = tuple(range(100, 150))
    drawn = verify.choose_seeds(seeds, 2, 0)
    assert drawn == verify.choose_seeds(seeds, 2, 0) and set(drawn) <= set(seeds)
    assert drawn != verify.choose_seeds(seeds, 2, 1)
    with pytest.raises(ValueError, match="out of range: 1 to 50"):
        verify.choose_seeds(seeds, 51, 0)


def test_seeds_outside_the_study_or_without_a_study_are_refused_by_value(figures):
    with pytest.raises(SystemExit, match=r"\[7\] are not seeds of the committed study 'cartpole'"):
        verify.main(["--study", "cartpole", "--figures", str(figures), "--seeds", "7,101"])
    with pytest.raises(SystemExit, match="is not a comma-separated list"):
        verify.main(["--study", "cartpole", "--figures", str(figures), "--seeds", "a,b"])
    with pytest.raises(SystemExit, match="--seeds needs --study NAME"):
        verify.main(["--figures", str(figures), "--seeds", "101"])


def test_missing_evidence_says_which_file_and_how_to_make_it(tmp_path):
    with pytest.raises(FileNotFoundError, match="per_seed.csv.*05_verdict"):
        files.read(tmp_path, STUDY)


def test_the_rows_file_is_not_the_figures_sidecar():
    where = files.folder(REPO / "figures", STUDY)
    sidecar = json.loads((where / "verdict.json").read_text())
    rows = json.loads((where / "rows.json").read_text())
    assert "figure" in sidecar and rows["rows"]


def test_a_sample_below_one_is_refused_naming_the_flag():
    with pytest.raises(SystemExit, match="--sample 0 must be at least 1"):
        verify.main(["--sample", "0"])
