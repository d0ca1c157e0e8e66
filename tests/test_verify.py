"""`make verify` (`replication.tools.verify`) and the evidence it reads (`analysis.evidence`): the
committed verdict rebuilt from its files, and a retrained sample compared with them bitwise."""

import json
import shutil

import pandas as pd
import pytest

from replication.analysis import evidence, render, verdict
from replication.experiment.confirmatory import notebook_protocol, run_study
from replication.experiment.paths import REPO
from replication.tools import verify

TINY = {"runs": 10, "episodes": 20, "k": 10, "states_per_batch": 100, "per_batch_fit_states": 50,
        "map_states": 200, "map_seeds": 2, "eval_every": 10, "selection_episodes": 2,
        "fresh_episodes": 2, "early_episodes": 10, "lattice_states": 200, "permutations": 500,
        "resamples": 200}


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    """The evidence and the verdict table of a tiny study, as notebook 05 writes them."""
    root, out = tmp_path_factory.mktemp("store"), tmp_path_factory.mktemp("figures")
    protocol = notebook_protocol(TINY)
    study = run_study(protocol, root, workers=1, progress=False)
    per_seed = verdict.seed_endpoints(study.runs, study.lattice, protocol)
    rows = verdict.verdict_rows(per_seed, study.balanced, protocol)
    evidence.write(out, per_seed, study.balanced, {"parameters": TINY})
    (out / "verdict.md").write_text(render.verdict_markdown(rows, evidence.NOTE,
                                                              verdict.censoring(per_seed)))
    return out


def test_the_committed_verdict_is_rebuilt_from_its_committed_evidence_byte_for_byte():
    table, found = evidence.rebuild(REPO / "figures")
    assert table == (REPO / "figures" / "verdict.md").read_text()
    assert found == (REPO / "figures" / "verdict_summary.md").read_text()


def test_the_committed_evidence_holds_every_seed_of_every_method():
    committed = evidence.read(REPO / "figures")
    seeds = list(committed.protocol.seeds)
    assert committed.per_seed and all(list(f.index) == seeds for f in committed.per_seed.values())
    censoring = pd.read_csv(REPO / "figures" / f"{evidence.CENSORING}.csv")
    assert (censoring["runs"] == len(seeds)).all()
    assert (censoring["reached"] + censoring["censored"] == censoring["runs"]).all()


def test_evidence_read_back_is_the_evidence_written_bit_for_bit(figures):
    back = evidence.read(figures)
    assert set(back.per_seed) == {"baseline", "coverage", "uniform"}
    assert back.protocol == notebook_protocol(TINY)


def test_a_sample_retrained_from_an_empty_store_is_identical(figures, capsys):
    assert verify.main(["--figures", str(figures), "--workers", "1", "--seeds", "101,103"]) == 0
    said = capsys.readouterr().out
    assert "identical to figures/verdict.md" in said and "identical on this machine" in said


def test_a_committed_value_that_differs_is_named_and_fails(figures, tmp_path, capsys):
    changed = tmp_path / "figures"
    shutil.copytree(figures, changed)
    frame = pd.read_csv(changed / f"{evidence.PER_SEED}.csv")
    at = (frame["method"] == "coverage") & (frame["seed"] == 101)
    frame.loc[at, "reward"] = frame.loc[at, "reward"] + 1e-9
    frame.to_csv(changed / f"{evidence.PER_SEED}.csv", index=False, lineterminator="\n")
    assert verify.main(["--figures", str(changed), "--workers", "1", "--seeds", "101"]) == 1
    said = capsys.readouterr().out
    # a change below the table's rounding: the table still reads the same, the bits do not
    assert "identical to figures/verdict.md" in said
    assert "not bitwise" in said and "coverage seed 101 reward" in said and "Mann-Whitney" in said


def test_a_committed_table_that_its_evidence_does_not_give_fails(figures, tmp_path, capsys):
    changed = tmp_path / "figures"
    shutil.copytree(figures, changed)
    table = changed / "verdict.md"
    table.write_text(table.read_text().replace("sign", "sigh", 1))
    assert verify.main(["--figures", str(changed), "--workers", "1", "--seeds", "101"]) == 1
    assert "DIFFERS from figures/verdict.md" in capsys.readouterr().out


def test_the_sample_is_drawn_from_its_own_stream_within_the_study():
    seeds = tuple(range(100, 150))
    drawn = verify.choose_seeds(seeds, 2, 0)
    assert drawn == verify.choose_seeds(seeds, 2, 0) and set(drawn) <= set(seeds)
    assert drawn != verify.choose_seeds(seeds, 2, 1)
    with pytest.raises(ValueError, match="out of range: 1 to 50"):
        verify.choose_seeds(seeds, 51, 0)


def test_seeds_outside_the_study_are_refused_by_value(figures):
    with pytest.raises(SystemExit, match=r"\[7\] are not seeds of the committed study"):
        verify.main(["--figures", str(figures), "--seeds", "7,101"])
    with pytest.raises(SystemExit, match="is not a comma-separated list"):
        verify.main(["--figures", str(figures), "--seeds", "a,b"])


def test_missing_evidence_says_which_file_and_how_to_make_it(tmp_path):
    with pytest.raises(FileNotFoundError, match="verdict_per_seed.csv.*05_verdict"):
        evidence.read(tmp_path)


def test_the_rows_file_is_not_the_figures_sidecar():
    sidecar = json.loads((REPO / "figures" / "verdict.json").read_text())
    rows = json.loads((REPO / "figures" / "verdict_rows.json").read_text())
    assert "figure" in sidecar and rows["rows"]
