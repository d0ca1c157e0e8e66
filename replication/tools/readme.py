"""Put generated tables into the README: ``python -m replication.tools.readme`` (``make readme``).

Each block between ``<!-- BEGIN generated: PATH -->`` and ``<!-- END generated -->`` in README.md is
replaced by the current content of PATH (a file written by a notebook), so no number in the README
is typed by hand. ``make reproduce`` runs this after the notebooks.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from replication.experiment.paths import REPO
BLOCK = re.compile(r"(<!-- BEGIN generated: (?P<path>[^ ]+) -->\n)(?P<body>.*?)(<!-- END generated -->)",
                   re.DOTALL)


def render(text: str, repo: Path = REPO) -> str:
    def replace(match: re.Match) -> str:
        source = repo / match.group("path")
        if not source.exists():
            raise FileNotFoundError(f"{source} is missing: run `make reproduce` first")
        return match.group(1) + source.read_text().rstrip("\n") + "\n" + match.group(4)
    return BLOCK.sub(replace, text)


def main() -> int:
    readme = REPO / "README.md"
    text = readme.read_text()
    new = render(text)
    if new != text:
        readme.write_text(new)
        print("README.md: generated blocks updated")
    else:
        print("README.md: generated blocks already current")
    return 0


if __name__ == "__main__":
    sys.exit(main())
