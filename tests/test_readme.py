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
