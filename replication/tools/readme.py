"""Put generated tables into the README and its pages: ``python -m replication.tools.readme``
(``make readme``).

Each block between ``<!-- BEGIN generated: PATH -->`` and ``<!-- END generated -->`` in `PAGES` is
replaced by the current content of PATH (a file written by a notebook), so no number in the README
is typed by hand; the notebooks' markdown cells get the same treatment (`render_notebook`: each
notebook's first cell says how long it runs). ``make reproduce`` runs this after the notebooks.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from replication.experiment.paths import REPO
BLOCK = re.compile(r"(<!-- BEGIN generated: (?P<path>[^ ]+) -->\n)(?P<body>.*?)(<!-- END generated -->)",
                   re.DOTALL)


HEADING = re.compile(r"^(#{1,6}) ", re.MULTILINE)


def fit_headings(content: str, level: int) -> str:
    """`content` with its headings shifted so that its highest one sits at `level` + 1 (under
    the host's heading of `level`), the others kept below it in the same order: a generated
    table never adds a heading at the wrong level of the page it is pasted into."""
    found = [len(m.group(1)) for m in HEADING.finditer(content)]
    if not found:
        return content
    shift = level + 1 - min(found)
    return HEADING.sub(lambda m: "#" * min(6, len(m.group(1)) + shift) + " ", content)


def render(text: str, repo: Path = REPO) -> str:
    """`text` with every generated block replaced by its file's content (headings fitted to
    the block's place, `fit_headings`)."""
    def replace(match: re.Match) -> str:
        source = repo / match.group("path")
        if not source.exists():
            raise FileNotFoundError(f"{source} is missing: run `make reproduce` first")
        above = [len(m.group(1)) for m in HEADING.finditer(text, 0, match.start())]
        content = fit_headings(source.read_text().rstrip("\n"), above[-1] if above else 0)
        return match.group(1) + content + "\n" + match.group(4)
    return BLOCK.sub(replace, text)


def render_notebook(path: Path, repo: Path = REPO) -> bool:
    """Fill the generated blocks of the markdown cells of the notebook at `path` (its first cell
    says how long it runs, `replication.tools.reproduce.RUN_TIMES`); True when it changed. Only
    the markdown sources change: the file is rewritten in its own JSON layout."""
    import json

    notebook = json.loads(path.read_text())
    changed = False
    for cell in notebook["cells"]:
        if cell["cell_type"] != "markdown":
            continue
        text = "".join(cell["source"])
        new = render(text, repo)
        if new != text:
            cell["source"], changed = new.splitlines(keepends=True), True
    if changed:
        path.write_text(json.dumps(notebook, indent=1, ensure_ascii=False) + "\n")
    return changed


PAGES = ("README.md", "figures/README.md", "figures/studies/README.md", "benchmarks/README.md",
         "data/README.md")
"""The pages whose generated blocks `main` fills: the front page and the four it links for
detail (exploratory results, the studies' tables, benchmarks and budget, engine and store)."""


def main() -> int:
    for name in PAGES:
        page = REPO / name
        text = page.read_text()
        new = render(text)
        if new != text:
            page.write_text(new)
        print(f"{name}: generated blocks {'updated' if new != text else 'already current'}")
    # the sources, and the published executed copies, whose run-time sentence must say the same
    for folder in ("notebooks", "figures/notebooks"):
        for notebook in sorted((REPO / folder).glob("[0-9]*.ipynb")):
            if render_notebook(notebook):
                print(f"{folder}/{notebook.name}: generated blocks updated")
    return 0


if __name__ == "__main__":
    sys.exit(main())
