"""How long `make reproduce`'s notebooks take, recorded by the runs themselves: each notebook's
wall time and its slowest cells in ``<data>/reproduce.json``, and at paper scale the table
``figures/reproduce_times.md``, one run-time sentence per notebook (``figures/notebook_times/``,
for its first cell) and the README's total (``figures/reproduce_total.md``).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

from replication.experiment.paths import DATA, FIGURES, executed_path

__all__ = ["MIN_CELL_SECONDS", "cell_times", "times_markdown", "record_times", "TIMES",
           "RUN_TIMES", "run_time_sentence", "total_sentence", "TOTAL", "TARGET_MINUTES",
           "GOAL_MINUTES", "rewrite_tables", "write_unrecorded", "resumed", "stored_chunks"]


MIN_CELL_SECONDS = 20
"""Cells at least this long are listed in the table of where each notebook's time goes."""


def cell_times(executed: Path, minimum: float | None = None) -> list[dict]:
    """The code cells of an executed notebook that took at least `minimum` seconds (default
    `MIN_CELL_SECONDS`; papermill's own per-cell durations): index, first source line, seconds."""
    import nbformat

    minimum = MIN_CELL_SECONDS if minimum is None else minimum
    if not executed.exists():
        return []
    cells, section = [], ""
    for index, cell in enumerate(nbformat.read(executed, as_version=4).cells):
        if cell.cell_type == "markdown":
            headings = [line.lstrip("#").strip() for line in cell.source.splitlines()
                        if line.startswith("#")]
            section = headings[-1] if headings else section
        seconds = cell.get("metadata", {}).get("papermill", {}).get("duration")
        if cell.cell_type == "code" and seconds is not None and seconds >= minimum:
            first = next((line.strip() for line in cell.source.splitlines() if line.strip()), "")
            cells.append({"cell": index, "section": section[:80], "source": first[:80],
                          "seconds": float(seconds)})
    return cells


def resumed(r: dict) -> bool:
    """Whether a recorded run started on a store that already held results (`stored_chunks`
    before its first notebook): its times leave out whatever it reused. Notebooks of one run in
    sequence reuse each other's results; that is the run's own time, not a resumption. A run
    recorded before the count was kept carries ``resumed: true`` where its commit says so."""
    return bool(r.get("store_chunks_at_start") or r.get("resumed"))


def stored_chunks(data: Path) -> int:
    """The chunks of results a data folder's store holds (their manifests), before a run."""
    from replication.experiment.paths import store_root

    root = store_root(data)
    return sum(1 for _ in root.rglob("chunks/*.json")) if root.exists() else 0


def times_markdown(record: dict[str, dict]) -> str:
    """The latest recorded wall time of every notebook, with the commit and date of its run, then
    the cells that took most of it. A resumed run (`resumed`) is marked: its time is a lower
    bound of a run from an empty store."""
    lines = ["| notebook | wall time | measured at commit | on |", "|---|---|---|---|"]
    for name, r in sorted(record.items()):
        mark = " (resumed: a lower bound)" if resumed(r) else ""
        lines.append(f"| `{name}` | {r['seconds'] / 60:.1f} min ({r['seconds']:.0f} s){mark} | "
                     f"`{r['git_commit'][:12]}` | {r['date']} |")
    total = sum(r["seconds"] for r in record.values())
    commits = {r["git_commit"] for r in record.values()}
    lines.append(f"| **all** | **{total / 60:.1f} min** | "
                 + ("one run" if len(commits) == 1 else "sum over the runs above") + " | |")
    cores = {r["cores"] for r in record.values()}
    text = "\n".join(lines) + (
        f"\n\nMeasured by `make reproduce` (`replication.tools.reproduce`), {', '.join(map(str, sorted(cores)))} "
        "cores, notebooks in sequence; each notebook's latest run (`--only` runs update their rows). "
        "A run reuses whatever the store already holds (results of the same config and code), so "
        "these are the times of those runs; on an empty store every run is trained and measured "
        "first. A row marked resumed started on a store that already held results (the chunks "
        "it found are recorded as `store_chunks_at_start`): its time leaves those out.\n")
    cells = [(name, c) for name, r in sorted(record.items()) for c in r.get("cells", [])]
    if cells:
        rows = ["| notebook | cell | under the heading | its first line | wall time |",
                "|---|---|---|---|---|"]
        rows += [f"| `{name}` | {c['cell']} | {c.get('section', '').replace('|', '/')} | "
                 f"`{c['source'].replace('|', '/')}` | "
                 f"{c['seconds'] / 60:.1f} min ({c['seconds']:.0f} s) |" for name, c in cells]
        text += (f"\nWhere the time goes: the cells of at least {MIN_CELL_SECONDS} s (papermill's "
                 "per-cell durations in the executed copies, `data/executed/`).\n\n"
                 + "\n".join(rows) + "\n")
    return text


def _with_cells(record: dict[str, dict], data: Path) -> dict[str, dict]:
    """`record` with the per-cell times of every run that lacks them (a run just recorded, or one
    recorded before cells were) read from its executed copy under `data`; the others kept."""
    for name, r in record.items():
        r.setdefault("cells", cell_times(executed_path(data, name)))
    return record


def record_times(times: dict[str, float], run: Any, report: dict, known: set[str],
                 at_start: int | None = None) -> None:
    """Record this run's notebook `times` (and the store's chunks when the run started,
    `at_start`) in `run`'s data folder and, at paper scale, in the committed table and
    sentences."""
    import datetime

    from replication.experiment.provenance import git_commit, git_dirty, write_json

    data, quick = run.data, not run.paper
    commit = git_commit().removesuffix("-dirty")
    path = data / "reproduce.json"
    previous = {} if quick else _committed_times(run.figures)
    if path.exists():
        previous.update(json.loads(path.read_text()).get("notebooks", {}))
    today = datetime.date.today().isoformat()
    record = {**previous, **{name: {"seconds": seconds, "git_commit": commit, "date": today,
                                    "cores": os.cpu_count(), "git_dirty": git_dirty(),
                                    "store_chunks_at_start": at_start}
                             for name, seconds in times.items()}}
    record = _with_cells({name: r for name, r in record.items() if name in known}, data)
    from replication.experiment.codepaths import machine

    write_json(path, {"seconds": times, "total_seconds": sum(times.values()),
                      "git_commit": commit, "git_dirty": git_dirty(), "cores": os.cpu_count(),
                      "machine": machine(), "scale": run.scale, "reproduction": report,
                      "notebooks": record})
    if not quick:
        write_json(run.figures / TIMES, {"notebooks": record})
        (run.figures / "reproduce_times.md").write_text(times_markdown(record))
        _write_run_times(record, run.figures)


TIMES = "reproduce_times.json"
"""The committed record of every notebook's latest paper-scale run (the rows of
``reproduce_times.md``): an ``--only`` run in a fresh clone, whose ``data/`` is empty, keeps the
rows of the notebooks it did not rerun."""


def _committed_times(figures: Path) -> dict[str, dict]:
    path = figures / TIMES
    return json.loads(path.read_text()).get("notebooks", {}) if path.exists() else {}


RUN_TIMES = "notebook_times"
"""The folder under the figures of one sentence per notebook on its paper-scale run time, for
its first markdown cell (`replication.tools.readme` fills the cell's generated block from it)."""


def run_time_sentence(name: str, r: dict | None) -> str:
    """What a user who opens notebook `name` at its defaults should know about its run time
    (`r`: its latest recorded paper-scale run; None: none recorded yet)."""
    if r is None:
        said = (f"**Run time.** No paper-scale run of this notebook is recorded yet (`python -m "
                f"replication.tools.reproduce --only {name}` records one). ")
    else:
        took = f"{r['seconds'] / 60:.0f} min" if r["seconds"] >= 90 else f"{r['seconds']:.0f} s"
        said = (f"**Run time.** At its defaults this notebook took {took} on "
                f"{r['cores']} cores (`make reproduce` at commit `{r['git_commit'][:12]}`, "
                f"{r['date']}; results already in the store are reused)"
                + (": that run resumed a store holding earlier results, so from an empty store "
                   "it takes longer. " if resumed(r) else ". "))
    return (said + "For a smoke-scale run, start "
            "JupyterLab with `COVERAGE_DRL_QUICK=1 make lab` (each parameter's `quick` value, "
            "declared beside it or in the notebook's study, outputs to `data/quick` and "
            "`figures/quick`), or pass smaller parameters.\n")


TARGET_MINUTES = 90
"""The time budget of `make reproduce` at paper scale on 2 cores, every notebook included."""
GOAL_MINUTES = 60
"""The goal beyond it: everything reruns in an hour on a laptop's 2 cores."""


def _against(total_minutes: float, minutes: int) -> str:
    return f"{'above' if total_minutes > minutes else 'within'} the {minutes}-minute"


def total_sentence(record: dict[str, dict]) -> str:
    """How long `make reproduce` takes at paper scale, from the recorded runs, for the README's
    commands (a sum of each notebook's latest run: the runs may come from different commits),
    against the budget (`TARGET_MINUTES`) and the goal (`GOAL_MINUTES`); a sum with resumed
    rows is a lower bound, and says which."""
    total = sum(r["seconds"] for r in record.values()) / 60
    cores = sorted({r["cores"] for r in record.values()})
    partial = sorted(name for name, r in record.items() if resumed(r))
    about = (f"at least {total:.0f} min" if partial else f"about {total:.0f} min")
    said = (f"At paper scale `make reproduce` takes {about} on "
            f"{'/'.join(map(str, cores))} cores, {_against(total, TARGET_MINUTES)} target and "
            f"{_against(total, GOAL_MINUTES)} goal: the sum of each notebook's latest recorded "
            f"run ({len(record)} notebooks, [`figures/reproduce_times.md`]"
            "(figures/reproduce_times.md), which also says where the time goes)")
    if partial:
        said += (f"; {', '.join(f'`{n}`' for n in partial)} resumed a store that already held "
                 "results, so its row is a lower bound")
    return said + ".\n"


TOTAL = "reproduce_total.md"
"""The figures file of `total_sentence` (a generated block of the README)."""


def _write_run_times(record: dict[str, dict], figures: Path) -> None:
    folder = figures / RUN_TIMES
    folder.mkdir(parents=True, exist_ok=True)
    for name, r in record.items():
        (folder / f"{name}.md").write_text(run_time_sentence(name, r))
    (figures / TOTAL).write_text(total_sentence(record))


def write_unrecorded(known: set[str], figures: Path = FIGURES) -> list[str]:
    """The run-time sentence of every notebook of `known` without a recorded paper-scale run
    (a study committed before its runs); the names written."""
    recorded = _committed_times(figures)
    missing = sorted(known - set(recorded))
    folder = figures / RUN_TIMES
    folder.mkdir(parents=True, exist_ok=True)
    for name in missing:
        (folder / f"{name}.md").write_text(run_time_sentence(name, None))
    return missing


def rewrite_tables(data: Path = DATA, figures: Path = FIGURES) -> int:
    """``--tables``: the table, the run-time sentences and the README's total of `figures`
    rewritten from the record (`data`'s ``reproduce.json``, else the committed one in
    `figures`), nothing run."""
    path = data / "reproduce.json"
    if path.exists():
        record = json.loads(path.read_text()).get("notebooks", {})
    elif (figures / TIMES).exists():
        record = _committed_times(figures)
    else:
        print(f"{path} and {figures / TIMES} are missing: run `make reproduce` first",
              file=sys.stderr)
        return 1
    record = _with_cells(record, data)
    (figures / "reproduce_times.md").write_text(times_markdown(record))
    _write_run_times(record, figures)
    print(f"[reproduce] {figures}/reproduce_times.md, its run-time sentences and total rewritten "
          "from the record")
    return 0
