"""The README is the front page: short, its links and paths real, its snippets running."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
from replication.tools.readme import PAGES
GENERATED = ("data/", "figures/quick", "site/", ".venv")
"""Folders that only `make` creates: a path under them is named, not committed."""


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower().replace("`", ""))
    return text.replace(" ", "-")


def _outside_code(text: str) -> str:
    return re.sub(r"```.*?```", "", text, flags=re.DOTALL)


def test_the_readme_fits_a_front_page_and_opens_with_the_verdict():
    text = (REPO / "README.md").read_text()
    # every study's plain sentences first (the fourth study's answer first), then how to start, the first study's summary and a
    # module map that names every module; every study's table one click away, everything
    # exploratory elsewhere
    assert len(text.splitlines()) <= 300
    headings = re.findall(r"^## (.+)$", text, re.M)
    assert headings[:3] == ["The verdict", "Quick start", "The first study in detail"]
    verdict = text[text.index("## The verdict"):text.index("## Quick start")]
    # the first block answers "does coverage maximization give a policy that covers more?" in
    # its first sentence; then every study with results, and the one still without them
    first = re.search(r"<!-- BEGIN generated: ([^ ]+) -->", verdict).group(1)
    assert first == "figures/studies/policy_coverage/plain.md"
    answer = (REPO / first).read_text().split("? ", 1)
    assert answer[0].startswith("Does coverage maximization give a policy")
    assert re.match(r"(Yes|No|Not shown)\b[^.]*\.", answer[1])
    for name in ("cartpole", "agent_coverage", "highway"):
        assert f"<!-- BEGIN generated: figures/studies/{name}/plain.md -->" in verdict
    assert "replication/studies/highway_budget.py" in verdict
    assert "[glossary](#glossary)" in verdict and "figures/studies/README.md" in verdict
    first_screen = "\n".join(text.splitlines()[:60])
    assert "make verify" in first_screen and "make reproduce QUICK=1" in first_screen
    tables = (REPO / "figures/studies/README.md").read_text()
    for name in ("cartpole", "agent_coverage", "highway", "policy_coverage"):
        assert f"<!-- BEGIN generated: figures/studies/{name}/table.md -->" in tables


@pytest.mark.parametrize("page", PAGES)
def test_every_link_of_a_page_points_at_something_that_exists(page):
    path = REPO / page
    text = _outside_code(path.read_text())
    anchors = {_slug(h) for h in re.findall(r"^#+ (.+)$", path.read_text(), re.M)}
    bad = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if target.startswith(("http://", "https://", "mailto:")):
            continue
        file, _, anchor = target.partition("#")
        where = (path.parent / file).resolve() if file else path
        if file and not where.exists():
            bad.append(target)
        elif anchor and where.suffix == ".md":
            known = anchors if not file else {
                _slug(h) for h in re.findall(r"^#+ (.+)$", where.read_text(), re.M)}
            if anchor not in known:
                bad.append(target)
    assert not bad, f"{page}: broken links {bad}"


def test_every_relative_path_the_readme_names_exists():
    text = (REPO / "README.md").read_text()
    named = set(re.findall(r"`((?:replication|notebooks|figures|benchmarks|tests|data|\.ci)/"
                           r"[\w./-]*)`", text))
    missing = [p for p in sorted(named) if "<" not in p and not p.startswith(GENERATED)
               and not (REPO / p).exists()]
    assert named and not missing, f"README names paths that do not exist: {missing}"


def test_the_readmes_python_snippets_run_as_pasted_with_no_warning(tmp_path):
    """Each snippet alone, as a reader pastes it: in a fresh interpreter whose environment has
    none of the pinned variables (a plain shell, not `make`), all at once."""
    from replication.experiment.codepaths import PINNED

    blocks = re.findall(r"```python\n(.*?)```", (REPO / "README.md").read_text(), re.DOTALL)
    assert len(blocks) >= 2
    plain = {k: v for k, v in os.environ.items() if k not in PINNED}
    running = [(block, subprocess.Popen([sys.executable, "-c", block], cwd=tmp_path, env=plain,
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True)) for block in blocks]
    for block, process in running:
        _, err = process.communicate(timeout=600)
        assert process.returncode == 0, f"snippet failed:\n{block}\n{err[-2000:]}"
        assert "Warning" not in err, f"snippet warns:\n{block}\n{err[-2000:]}"

def test_every_time_the_readme_states_is_pasted_from_a_committed_result_file():
    """A duration typed into the README goes stale; one inside a generated block comes from the
    file a command wrote (`make readme`)."""
    text = (REPO / "README.md").read_text()
    typed = re.sub(r"<!-- BEGIN generated: [^ ]+ -->.*?<!-- END generated -->", "", text,
                   flags=re.DOTALL)
    typed = re.sub(r"```.*?```", "", typed, flags=re.DOTALL)
    durations = re.findall(r"\b\d[\d.,]*\s*(?:s|sec|seconds?|min|minutes?|h|hours?)\b", typed)
    assert not durations, f"times typed into the README, not generated: {durations}"
    blocks = re.findall(r"<!-- BEGIN generated: ([^ ]+) -->", text)
    assert all((REPO / block).exists() for block in blocks)
    assert re.search(r"\d+ min", "".join((REPO / b).read_text() for b in blocks))
