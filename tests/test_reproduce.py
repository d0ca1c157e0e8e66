"""`make reproduce` stops at a failing notebook and names it and its cell."""

import os
from pathlib import Path

import nbformat
import pytest

from replication.experiment.paths import REPO

import replication.tools.reproduce as reproduce


def test_failing_notebook_stops_the_run_and_is_named(tmp_path, monkeypatch, capsys):
    notebooks = tmp_path / "notebooks"
    notebooks.mkdir()
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("x = 1"),
                nbformat.v4.new_code_cell("raise ValueError('boom in cell two')")]
    nb.metadata["kernelspec"] = {"name": reproduce.KERNEL, "display_name": "k",
                                 "language": "python"}
    nbformat.write(nb, notebooks / "90_failing.ipynb")
    nbformat.write(nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("1")]),
                   notebooks / "91_never_run.ipynb")
    monkeypatch.setattr(reproduce, "NOTEBOOKS", notebooks)
    monkeypatch.setattr(reproduce, "DATA", tmp_path / "data")
    monkeypatch.setattr(reproduce, "FIGURES", tmp_path / "figures")
    assert reproduce.main([]) == 1
    err = capsys.readouterr().err
    assert "FAILED: 90_failing.ipynb, cell 2" in err and "boom in cell two" in err
    assert (tmp_path / "data" / "executed" / "90_failing.ipynb").exists()
    assert not (tmp_path / "data" / "executed" / "91_never_run.ipynb").exists()
    assert not (tmp_path / "data" / "reproduce.json").exists()


def test_reproduce_records_wall_times(tmp_path, monkeypatch):
    import json

    notebooks = tmp_path / "notebooks"
    notebooks.mkdir()
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("x = 1")])
    nb.metadata["kernelspec"] = {"name": reproduce.KERNEL, "display_name": "k",
                                 "language": "python"}
    nbformat.write(nb, notebooks / "90_ok.ipynb")
    monkeypatch.setattr(reproduce, "NOTEBOOKS", notebooks)
    monkeypatch.setattr(reproduce, "DATA", tmp_path / "data")
    monkeypatch.setattr(reproduce, "FIGURES", tmp_path / "figures")
    (tmp_path / "figures").mkdir()
    assert reproduce.main([]) == 0
    record = json.loads((tmp_path / "data" / "reproduce.json").read_text())
    assert set(record["seconds"]) == {"90_ok"} and record["total_seconds"] > 0
    assert "git_dirty" in record
    table = (tmp_path / "figures" / "reproduce_times.md").read_text()
    assert "`90_ok`" in table and "**all**" in table
    # the executed copy and the run-time sentence go to the figures it was given, nowhere else
    assert (tmp_path / "figures" / "notebooks" / "90_ok.ipynb").exists()
    assert (tmp_path / "figures" / "notebook_times" / "90_ok.md").exists()
    assert not (REPO / "figures" / "notebooks" / "90_ok.ipynb").exists()
    assert record["notebooks"]["90_ok"]["store_chunks_at_start"] == 0
    # a run that starts on a store holding results is recorded as resumed: a lower bound
    chunk = tmp_path / "data" / "runs" / "cartpole" / "baseline" / "abc" / "chunks"
    chunk.mkdir(parents=True)
    (chunk / "0.json").write_text("{}")
    assert reproduce.main([]) == 0
    record = json.loads((tmp_path / "data" / "reproduce.json").read_text())
    assert record["notebooks"]["90_ok"]["store_chunks_at_start"] == 1
    assert "(resumed: a lower bound)" in (tmp_path / "figures" / "reproduce_times.md").read_text()


def test_reproduce_lists_the_cells_that_take_the_time(tmp_path, monkeypatch):
    import json

    notebooks = tmp_path / "notebooks"
    notebooks.mkdir()
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell("# Title\n\n## Training"),
                                         nbformat.v4.new_code_cell("x = 1"),
                                         nbformat.v4.new_code_cell("# the slow one\nimport time\ntime.sleep(0.5)")])
    nb.metadata["kernelspec"] = {"name": reproduce.KERNEL, "display_name": "k", "language": "python"}
    nbformat.write(nb, notebooks / "90_ok.ipynb")
    monkeypatch.setattr(reproduce, "NOTEBOOKS", notebooks)
    monkeypatch.setattr(reproduce, "DATA", tmp_path / "data")
    monkeypatch.setattr(reproduce, "FIGURES", tmp_path / "figures")
    monkeypatch.setattr("replication.tools.times.MIN_CELL_SECONDS", 0.4)
    (tmp_path / "figures").mkdir()
    assert reproduce.main([]) == 0
    path = tmp_path / "data" / "reproduce.json"
    record = json.loads(path.read_text())
    cells = record["notebooks"]["90_ok"]["cells"]
    assert [(c["cell"], c["section"], c["source"]) for c in cells] == [(2, "Training", "# the slow one")]
    assert 0.4 <= cells[0]["seconds"] < 30
    table = (tmp_path / "figures" / "reproduce_times.md").read_text()
    assert "| `90_ok` | 2 | Training | `# the slow one` |" in table
    # --tables rebuilds the table, taking cells missing from the record from the executed copy
    del record["notebooks"]["90_ok"]["cells"]
    path.write_text(json.dumps(record))
    (tmp_path / "figures" / "reproduce_times.md").unlink()
    (tmp_path / "figures" / "reproduce_total.md").unlink()
    assert reproduce.main(["--tables"]) == 0
    assert (tmp_path / "figures" / "reproduce_times.md").read_text() == table
    assert "the 90-minute target" in (tmp_path / "figures" / "reproduce_total.md").read_text()
    # without data's record (a fresh clone), from the committed one in the figures
    path.unlink()
    (tmp_path / "figures" / "reproduce_times.md").unlink()
    assert reproduce.main(["--tables"]) == 0
    assert "| `90_ok` |" in (tmp_path / "figures" / "reproduce_times.md").read_text()


def test_unknown_notebook_is_refused(monkeypatch):
    import pytest

    with pytest.raises(SystemExit, match="unknown notebook"):
        reproduce.notebooks(["99_nope"])


def test_rewritten_outputs_do_not_make_the_tree_dirty(tmp_path, monkeypatch):
    import subprocess

    import replication.experiment.provenance as provenance

    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    for name in ("figures/a.png", "README.md", "replication/x.py"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("1")
    subprocess.run(["git", "-C", str(tmp_path), "add", "."], check=True)
    subprocess.run(["git", "-C", str(tmp_path), "-c", "user.email=a@b", "-c", "user.name=a",
                    "commit", "-qm", "x"], check=True)
    monkeypatch.setattr(provenance, "REPO", tmp_path)
    (tmp_path / "figures/a.png").write_text("2")
    (tmp_path / "README.md").write_text("2")
    assert provenance.git_dirty() is False and not provenance.git_commit().endswith("-dirty")
    (tmp_path / "replication/x.py").write_text("2")
    assert provenance.git_dirty() is True and provenance.git_commit().endswith("-dirty")


def test_report_alone_compares_the_headlines_in_figures_with_the_committed_ones(tmp_path, monkeypatch):
    import json

    def headline(definition, estimate):
        row = {"method": "coverage", "metric": "apc", "estimate": estimate, "low": estimate - 1,
               "high": estimate + 1}
        return {"definition": definition, "rows": {"reference": [row]}}

    figures = tmp_path / "figures"
    figures.mkdir()
    (figures / "cartpole_headline.json").write_text(json.dumps(headline("50 runs", 10.0)))
    (figures / "highway_headline.json").write_text(json.dumps(headline("300 episodes", 30.0)))
    committed = {"cartpole": headline("50 runs", 20.0), "highway": headline("400 episodes", 5.0)}
    monkeypatch.setattr(reproduce, "FIGURES", figures)
    monkeypatch.setattr(reproduce, "committed_headlines", lambda: committed)
    assert reproduce.main(["--report"]) == 0
    text = (figures / "reproduction_report.md").read_text()
    assert "| +20.0 % [+19.0, +21.0] | +10.0 % [+9.0, +11.0] | **DIFFERS** |" in text
    assert "| +5.0 % [+4.0, +6.0] | +30.0 % [+29.0, +31.0] | *other definition* |" in text


def test_on_a_cluster_notebooks_run_side_by_side_each_after_those_it_reads(tmp_path, monkeypatch,
                                                                         capsys):
    import contextlib
    import threading
    import time
    from concurrent.futures import ThreadPoolExecutor

    notebooks = tmp_path / "notebooks"
    notebooks.mkdir()
    for name in ("05_verdict", "06_agent_coverage", "07_other"):
        nbformat.write(nbformat.v4.new_notebook(), notebooks / f"{name}.ipynb")
    events, lock = [], threading.Lock()

    def fake(notebook, params, output, kernel=None, progress=True):
        with lock:
            events.append(("start", notebook.stem))
        time.sleep(0.3)
        with lock:
            events.append(("end", notebook.stem))

    monkeypatch.setattr(reproduce, "NOTEBOOKS", notebooks)
    monkeypatch.setattr(reproduce, "DATA", tmp_path / "data")
    monkeypatch.setattr(reproduce, "FIGURES", tmp_path / "figures")
    monkeypatch.setattr(reproduce, "execute_notebook", fake)
    monkeypatch.setattr(reproduce, "_notebook_pool", ThreadPoolExecutor)  # the fake, in process
    monkeypatch.setattr(reproduce, "publish", lambda *a: None)
    monkeypatch.setattr(reproduce, "_scheduler", lambda name, address: {"scheduler": address})
    monkeypatch.setattr("replication.experiment.cluster.connect",
                        lambda address: contextlib.nullcontext((None, 2)))
    assert reproduce.main(["--scheduler", "tcp://127.0.0.1:1"]) == 0
    assert events.index(("start", "06_agent_coverage")) > events.index(("end", "05_verdict"))
    assert events.index(("start", "07_other")) < events.index(("end", "05_verdict"))  # beside
    assert "3 of 3 notebooks side by side on tcp://127.0.0.1:1" in capsys.readouterr().out


def test_the_kernels_get_a_private_runtime_dir_so_sdl_prints_no_false_error(monkeypatch):
    import stat
    import subprocess
    import sys

    monkeypatch.delenv("XDG_RUNTIME_DIR", raising=False)
    render = ("from replication.envs.highway import render_highway_start; "
              "render_highway_start()")
    bare = subprocess.run([sys.executable, "-c", render], capture_output=True, text=True,
                          env={k: v for k, v in os.environ.items() if k != "XDG_RUNTIME_DIR"})
    assert "XDG_RUNTIME_DIR" in bare.stderr  # what a kernel printed before
    reproduce._runtime_dir()
    made = Path(os.environ["XDG_RUNTIME_DIR"])
    assert stat.S_IMODE(made.stat().st_mode) == 0o700
    fixed = subprocess.run([sys.executable, "-c", render], capture_output=True, text=True,
                           env=dict(os.environ))
    assert fixed.returncode == 0 and "XDG_RUNTIME_DIR" not in fixed.stderr
    reproduce._runtime_dir()  # one already set is kept
    assert os.environ["XDG_RUNTIME_DIR"] == str(made)


def test_papermill_s_notices_about_annotated_parameters_are_not_shown(caplog):
    import logging

    reproduce._quiet_parameter_parsing()
    with caplog.at_level(logging.WARNING):
        logging.getLogger("papermill.translators").warning(
            "Unable to parse line 16 'fit_sizes = [300]  # sizes  {quick: [50]}'.")
        logging.getLogger("papermill").warning("Passed unknown parameter: fit_sizes")
        logging.getLogger("papermill").warning("Input notebook has no parameters cell")
    assert [r.getMessage() for r in caplog.records] == ["Input notebook has no parameters cell"]


def test_a_tiny_run_passes_the_tests_parameters_into_one_folder(tmp_path):
    from replication.tools.notebook import quick_parameters, scale_values

    run = reproduce.plan("tiny", tmp_path)
    stem = "05_verdict"
    assert run.parameters[stem] == {**quick_parameters()[stem], **scale_values(stem, "tiny"),
                                    "data_dir": str(tmp_path / "data"),
                                    "figures_dir": str(tmp_path / "figures")}
    assert (run.data, run.figures, run.paper) == (tmp_path / "data", tmp_path / "figures", False)
    assert reproduce.plan("quick").figures == reproduce.FIGURES / "quick"
    assert reproduce.plan("paper") == reproduce.Plan("paper", {}, reproduce.DATA, reproduce.FIGURES)
    with pytest.raises(ValueError, match="--into is for --quick and --tiny runs"):
        reproduce.plan("paper", tmp_path)
    with pytest.raises(ValueError, match="'huge'"):
        reproduce.plan("huge")


@pytest.mark.parametrize("times, reported, count", [({"00_apc": 30.0}, False, "1 notebook in"),
                                                   ({"a": 60.0, "b": 60.0}, True, "2 notebooks in")])
def test_the_last_line_counts_right_and_names_the_report_only_when_written(times, reported, count,
                                                                           capsys):
    reproduce._where(reproduce.plan("paper", None), times, reported=reported)
    said = capsys.readouterr().out
    assert count in said and "wall times:" in said
    assert ("reproduction report:" in said) == reported
