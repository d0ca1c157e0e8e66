"""The README's generated blocks are filled from files, never typed."""

import pytest

from replication.tools.readme import render


def test_generated_block_takes_the_file_content(tmp_path):
    (tmp_path / "t.md").write_text("| a |\n|---|\n| 1 |\n")
    text = "intro\n<!-- BEGIN generated: t.md -->\nold numbers\n<!-- END generated -->\nend\n"
    out = render(text, tmp_path)
    assert "old numbers" not in out and "| 1 |" in out and out.endswith("end\n")
    assert render(out, tmp_path) == out


def test_missing_source_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="make reproduce"):
        render("<!-- BEGIN generated: nope.md -->\n<!-- END generated -->", tmp_path)


def test_a_notebooks_run_time_block_is_filled_from_its_file_and_nothing_else_changes(tmp_path):
    import json

    from replication.tools.readme import render_notebook
    from replication.tools.times import run_time_sentence

    (tmp_path / "t.md").write_text(run_time_sentence("01_cartpole", {
        "seconds": 1622.0, "cores": 2, "git_commit": "a5d1bcb" * 6, "date": "2026-12-16"}))
    cells = [{"cell_type": "markdown", "id": "a", "metadata": {},
              "source": ["# Title\n", "<!-- BEGIN generated: t.md -->\n", "old\n",
                         "<!-- END generated -->\n"]},
             {"cell_type": "code", "id": "b", "metadata": {}, "execution_count": None,
              "outputs": [], "source": ["x = 1"]}]
    path = tmp_path / "n.ipynb"
    path.write_text(json.dumps({"cells": cells, "metadata": {}, "nbformat": 4,
                                "nbformat_minor": 5}, indent=1) + "\n")
    assert render_notebook(path, tmp_path)
    out = json.loads(path.read_text())
    text = "".join(out["cells"][0]["source"])
    assert "took 27 min on 2 cores" in text and "old" not in text
    assert out["cells"][1] == cells[1]
    assert not render_notebook(path, tmp_path)


def test_every_notebook_opens_with_its_generated_run_time():
    import json

    from replication.experiment.paths import NOTEBOOKS

    notebooks = sorted(NOTEBOOKS.glob("[0-9]*.ipynb"))
    assert notebooks, f"no notebook in {NOTEBOOKS}"
    for path in notebooks:
        first = "".join(json.loads(path.read_text())["cells"][0]["source"])
        assert f"<!-- BEGIN generated: figures/notebook_times/{path.stem}.md -->" in first, path.name


def test_a_generated_tables_headings_sit_below_the_heading_it_is_pasted_under(tmp_path):
    (tmp_path / "t.md").write_text("## Seconds per batch\n\n| a |\n\n### detail\n")
    text = "# Page\n\n### Speed\n\n<!-- BEGIN generated: t.md -->\n<!-- END generated -->\n"
    out = render(text, tmp_path)
    assert "#### Seconds per batch" in out and "##### detail" in out
    assert "\n## Seconds" not in out


def test_every_published_executed_copy_says_the_recorded_run_time():
    import json

    from replication.experiment.paths import REPO

    copies = sorted((REPO / "figures" / "notebooks").glob("[0-9]*.ipynb"))
    assert copies, "no published executed copy"
    for path in copies:
        first = "".join(json.loads(path.read_text())["cells"][0]["source"])
        said = (REPO / "figures" / "notebook_times" / f"{path.stem}.md").read_text()
        assert said.strip() in first, path.name


def test_a_run_under_a_minute_and_a_half_is_said_in_seconds():
    from replication.tools.times import run_time_sentence

    r = {"cores": 2, "git_commit": "0" * 40, "date": "2026-12-18"}
    assert "took 22 s on 2 cores" in run_time_sentence("00_apc", {**r, "seconds": 21.8})
    assert "took 54 min on 2 cores" in run_time_sentence("01", {**r, "seconds": 3249})


def test_the_total_is_told_against_the_budget_and_the_goal_apart():
    from replication.tools.times import total_sentence

    r = {"cores": 2, "git_commit": "0" * 40, "date": "2026-12-25"}
    said = total_sentence({"a": {**r, "seconds": 50 * 60}, "b": {**r, "seconds": 30 * 60}})
    assert "about 80 min on 2 cores, within the 90-minute target and above the 60-minute goal" in said
    said = total_sentence({"a": {**r, "seconds": 100 * 60}})
    assert "above the 90-minute target and above the 60-minute goal" in said


def test_a_resumed_run_makes_its_row_and_the_total_a_lower_bound():
    from replication.tools.times import run_time_sentence, times_markdown, total_sentence

    r = {"cores": 2, "git_commit": "0" * 40, "date": "2026-12-25", "seconds": 600}
    record = {"a": {**r, "store_chunks_at_start": 0}, "b": {**r, "store_chunks_at_start": 12}}
    said = total_sentence(record)
    assert "takes at least 20 min" in said and "`b` resumed a store" in said and "`a`" not in said
    table = times_markdown(record)
    assert "| `b` | 10.0 min (600 s) (resumed: a lower bound) |" in table
    assert "| `a` | 10.0 min (600 s) |" in table
    assert "about 20 min" in total_sentence({"a": record["a"], "c": {**r, "resumed": False}})
    assert "so from an empty store it takes longer" in run_time_sentence("b", record["b"])
    assert "takes longer" not in run_time_sentence("a", record["a"])


def test_the_readme_says_the_recorded_paper_scale_time():
    import json

    from replication.experiment.paths import REPO
    from replication.tools.times import GOAL_MINUTES, TARGET_MINUTES, total_sentence

    record = json.loads((REPO / "figures" / "reproduce_times.json").read_text())["notebooks"]
    said = total_sentence(record)
    total = sum(r["seconds"] for r in record.values())
    partial = any(r.get("resumed") or r.get("store_chunks_at_start") for r in record.values())
    assert f"{'at least' if partial else 'about'} {total / 60:.0f} min" in said
    for minutes, what in ((TARGET_MINUTES, "target"), (GOAL_MINUTES, "goal")):
        side = "above" if total > 60 * minutes else "within"
        assert f"{side} the {minutes}-minute {what}" in said
    assert said.strip() in (REPO / "README.md").read_text()
    assert (REPO / "figures" / "reproduce_total.md").read_text() == said
