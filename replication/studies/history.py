"""Both runs of the first study, side by side: its committed first results and the portable rerun
that replaced them, each with its commit, the reason for the rerun, and whether every label held
(``figures/studies/cartpole/runs.md``, `both_runs`).

The first run's table is kept as committed (``first_run.md``, the bytes of ``figures/verdict.md``
at `FIRST_RUN`); the rerun's is the study's own ``table.md``. Rows match by position: both tables
hold the same 14 rows in the same order.
"""

from __future__ import annotations

import re

from replication.analysis import stats
from replication.analysis.report import PAPER_CARTPOLE

__all__ = ["FIRST_RUN", "RERUN", "REASON", "table_rows", "both_runs"]

FIRST_RUN = "d263ce8"
"""The commit of the first study's first results (run at its protocol commit ``73c0602``)."""

RERUN = "d3f5169"
"""The commit of the rerun whose results the study reports now."""

REASON = ("the DQN's matrix products were moved off MKL, whose kernel choice depends on the CPU "
          "vendor and on the row count, onto portable products (a fixed summation order, the "
          "same bytes on any x86-64 CPU), and the first run had committed no per-seed "
          "evidence to verify it by. The rerun retrained every run from an empty store on the "
          "same seeds and protocol and committed its per-seed evidence (`bd56878`)")
"""Why the first study was rerun (the rerun's commit message says so too)."""

_INTERVAL = re.compile(r"([+-]\d+\.\d) % \[([+-]\d+\.\d), ([+-]\d+\.\d)\]")


def table_rows(table: str) -> list[dict]:
    """A study table's rows: endpoint, comparison, increase, low, high and the sign verdict (the
    verdict cell before its first ';')."""
    rows = []
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 8 or not cells[2].endswith(("baseline", "uniform")):
            continue
        found = _INTERVAL.search(cells[4])
        if found is None:
            raise ValueError(f"no 'increase [low, high]' in the row {line!r}")
        estimate, low, high = (float(v) for v in found.groups())
        rows.append({"endpoint": cells[1], "comparison": cells[2], "increase": cells[4],
                     "estimate": estimate, "low": low, "high": high,
                     "sign": cells[7].split(";")[0]})
    return rows


def _declared(row: dict) -> str:
    """The paper's reading of a balanced-map row, as the first study declared it (compared)."""
    return stats.magnitude_verdict(row["low"], row["high"], PAPER_CARTPOLE["apc"])


def both_runs(first: str, rerun: str) -> str:
    """The first run's table (`first`, as committed at `FIRST_RUN`) and the rerun's (`rerun`)
    row by row, with whether each sign label held and the balanced-map rows read against the
    paper as the protocol declared."""
    old, new = table_rows(first), table_rows(rerun)
    if [(r["comparison"]) for r in old] != [r["comparison"] for r in new]:
        raise ValueError("the two tables' rows do not match by position")
    lines = [f"| endpoint | comparison | first run (`{FIRST_RUN}`) | its label | rerun "
             f"(`{RERUN}`) | its label | label held |", "|" + "---|" * 7]
    for a, b in zip(old, new):
        lines.append(f"| {b['endpoint']} | {b['comparison']} | {a['increase']} | {a['sign']} | "
                     f"{b['increase']} | {b['sign']} | {'yes' if a['sign'] == b['sign'] else 'NO'} |")
    held = sum(a["sign"] == b["sign"] for a, b in zip(old, new))
    balanced = [(a, b) for a, b in zip(old, new) if "balanced" in b["endpoint"]
                and b["comparison"] == "coverage vs baseline"]
    text = "\n".join(lines) + (
        f"\n\nThe first study ran twice on the same seeds (100-149) and protocol. The first "
        f"results were committed at `{FIRST_RUN}`; the rerun at `{RERUN}` replaced them on the "
        f"front page, because {REASON}. {held} of {len(new)} sign labels held.")
    for a, b in balanced:
        text += (f" The balanced-map row was declared a value of the paper's claim; compared "
                 f"with the paper's +{PAPER_CARTPOLE['apc']:.1f} % as declared, it reads "
                 f"\"{_declared(a)}\" in the first run and \"{_declared(b)}\" in the rerun (the "
                 "rerun's table leaves the comparison out and names that deviation: "
                 "reference-mode APC is not the paper's measure).")
    return text + "\n"
