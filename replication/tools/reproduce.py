"""Run every notebook through papermill: ``python -m replication.tools.reproduce [--quick | --tiny]
[--into DIR] [--only NAME] [--scheduler ADDRESS] [--tables] [--report]``.

Notebooks run in name order from ``notebooks/``. Each executed copy is saved in
``data/executed/<notebook>.ipynb``, never over the committed notebook; at paper scale its
stripped copy is published as ``figures/notebooks/<notebook>.ipynb``
(`replication.tools.executed`), the copy a reader opens. ``--quick`` passes the
smoke-scale parameters each notebook declares (``quick``, `replication.tools.notebook`), which
also send every output to ``data/quick/`` and ``figures/quick/`` so that a smoke run never replaces paper-scale results.
``--tiny`` runs the tests' scale (the ``tiny`` values over the quick ones) into ``data/tiny/``;
``--into DIR`` sends a quick or tiny run's data and figures to ``DIR/data`` and ``DIR/figures``.
``--scheduler tcp://HOST:8786`` runs the sweeps of every notebook that declares a ``scheduler``
parameter on that dask cluster (`replication.experiment.cluster`; the same bytes as a local run),
and the notebooks side by side, each once those it reads are done (`depends`).
The first failing notebook stops the run with exit status 1, naming the notebook and the failing
cell; results already written stay as they are (every write is atomic).

Wall times are recorded per notebook in ``<data>/reproduce.json`` (with the commit and whether
the tree was dirty) and, at paper scale, as the table ``figures/reproduce_times.md`` that the
README includes, with the cells that took at least `MIN_CELL_SECONDS` (``--tables`` rewrites it,
the run-time sentences and the total without running anything). A full run ends with the report
(``figures/reproduction_report.md``); ``--only`` runs skip it, and ``--report`` writes it without
running anything. A paper-scale run on a dirty tree says so loudly: its figures would come from
code that is in no commit.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from replication.experiment.paths import DATA, FIGURES, NOTEBOOKS, executed_path
from replication.tools.executed import publish
from replication.tools.notebook import quick_parameters, scale_values
from replication.tools.reproduction import committed_headlines, write_report
from replication.tools.times import record_times, rewrite_tables, stored_chunks, write_unrecorded

__all__ = ["notebooks", "quick_parameters", "execute_notebook", "main", "KERNEL", "Plan", "plan"]

KERNEL = "coverage-drl"


def notebooks(only: list[str] | None = None) -> list[Path]:
    found = sorted(NOTEBOOKS.glob("[0-9]*.ipynb"))
    if only:
        wanted = {Path(o).stem for o in only}
        unknown = wanted - {p.stem for p in found}
        if unknown:
            raise SystemExit(f"unknown notebook(s) {sorted(unknown)}; have {[p.stem for p in found]}")
        found = [p for p in found if p.stem in wanted]
    return found


def execute_notebook(notebook: Path, parameters: dict, output: Path, kernel: str = KERNEL,
                     progress: bool = True) -> None:
    """Run `notebook` through papermill with `parameters`, saving the executed copy at `output`
    (with a cell counter unless `progress` is False)."""
    import papermill

    output.parent.mkdir(parents=True, exist_ok=True)
    _runtime_dir()
    _quiet_parameter_parsing()
    papermill.execute_notebook(
        str(notebook), str(output), parameters=parameters, kernel_name=kernel,
        cwd=str(notebook.parent), progress_bar=progress and {
            "desc": f"  {notebook.stem}", "unit": "cell", "leave": False},
        log_output=False,
        # the kernel's own log: its warning that a local kernel's TCP is unencrypted is no error
        extra_arguments=["--IPKernelApp.log_level=ERROR"],
    )


class _ParameterNotices(logging.Filter):
    """Drops papermill's notices about the parameters cell: it cannot parse a line that carries
    a ``{quick: ..., tiny: ...}`` annotation and then calls that parameter unknown. Neither is
    an error: each notebook's own guard rejects an unknown parameter by name."""

    NOTICES = ("Unable to parse line", "Passed unknown parameter")

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith(self.NOTICES)


def _quiet_parameter_parsing() -> None:
    for name in ("papermill", "papermill.translators"):
        logger = logging.getLogger(name)
        if not any(isinstance(f, _ParameterNotices) for f in logger.filters):
            logger.addFilter(_ParameterNotices())


def _runtime_dir() -> None:
    """Give the kernels a private ``XDG_RUNTIME_DIR`` where none is set (a headless machine, CI):
    SDL, which highway-env's renderer starts, prints "error: XDG_RUNTIME_DIR is invalid" to
    stderr otherwise, a line that reads as a failure and is none."""
    if not os.environ.get("XDG_RUNTIME_DIR"):
        os.environ["XDG_RUNTIME_DIR"] = tempfile.mkdtemp(prefix="coverage-drl-runtime-")


def _warn_if_dirty(quick: bool) -> None:
    from replication.experiment.provenance import git_dirty

    if not quick and git_dirty():
        bar = "!" * 78
        print(f"{bar}\n[reproduce] WARNING: the working tree has uncommitted changes. The figures\n"
              f"and tables of this run come from code that is in no commit; commit first for\n"
              f"results anyone can trace.\n{bar}", file=sys.stderr, flush=True)


@dataclass(frozen=True)
class Plan:
    """What a run executes and where it writes: per notebook its parameters (none at paper
    scale), the folder of its executed copies and times (`data`) and of its figures."""

    scale: str
    """``paper``, ``quick`` (smoke) or ``tiny`` (the tests' scale: quick, then the tiny values)."""
    parameters: dict[str, dict]
    """notebook stem -> the parameters papermill passes (outputs folders included)."""
    data: Path
    """Where the executed copies and ``reproduce.json`` go."""
    figures: Path
    """Where the notebooks' figures and tables go."""

    @property
    def paper(self) -> bool:
        return self.scale == "paper"


def plan(scale: str = "paper", into: Path | None = None) -> Plan:
    """The `Plan` of a run at `scale`; `into`: one folder for everything a smoke or tiny run
    writes (``into/data``, ``into/figures``) instead of ``data/quick`` and ``figures/quick``."""
    if scale not in ("paper", "quick", "tiny"):
        raise ValueError(f"scale must be 'paper', 'quick' or 'tiny', got {scale!r}")
    if scale == "paper":
        if into is not None:
            raise ValueError("--into is for --quick and --tiny runs: a paper-scale run writes "
                             "data/ and figures/, where the README and the site read them")
        return Plan(scale, {}, DATA, FIGURES)
    if scale == "tiny" and into is None:
        into = DATA / "tiny"
    params = {stem: {**p, **(scale_values(stem, "tiny") if scale == "tiny" else {})}
              for stem, p in quick_parameters().items()}
    if into is None:
        return Plan(scale, params, DATA / "quick", FIGURES / "quick")
    into = Path(into).resolve()
    dirs = {"data_dir": str(into / "data"), "figures_dir": str(into / "figures")}
    return Plan(scale, {stem: {**p, **dirs} for stem, p in params.items()}, into / "data",
                into / "figures")


def _parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    scale = parser.add_mutually_exclusive_group()
    scale.add_argument("--quick", action="store_true", help="smoke-scale parameters")
    scale.add_argument("--tiny", action="store_true",
                       help="the tests' scale (smaller than --quick), into data/tiny/ or --into")
    parser.add_argument("--into", metavar="DIR", type=Path,
                        help="with --quick or --tiny: write data and figures under DIR")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="run only these notebooks")
    parser.add_argument("--scheduler", metavar="ADDRESS", default="",
                        help="a dask scheduler (tcp://HOST:8786): every notebook with a "
                             "scheduler parameter runs its sweeps on that cluster")
    parser.add_argument("--tables", action="store_true",
                        help="run nothing: rewrite figures/reproduce_times.md, the run-time "
                             "sentences and the README's total from data/reproduce.json (else "
                             "figures/reproduce_times.json), taking missing per-cell times from "
                             "the executed copies")
    parser.add_argument("--report", action="store_true",
                        help="run nothing: rewrite figures/reproduction_report.md, the headlines now in "
                             "figures/ beside those committed at HEAD (after --only runs, which skip it)")
    args = parser.parse_args(argv)
    try:
        args.plan = plan("quick" if args.quick else "tiny" if args.tiny else "paper", args.into)
    except ValueError as err:
        parser.error(str(err))
    return args


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    if args.tables:
        written = write_unrecorded({p.stem for p in notebooks()}, FIGURES)
        if written:
            print(f"[reproduce] run-time sentences of notebooks never run: {written}")
        return rewrite_tables(DATA, FIGURES)
    if args.report:
        write_report(committed_headlines(), FIGURES)
        return 0
    todo = notebooks(args.only)
    if not todo:
        print("no notebooks to run")
        return 0
    run = args.plan
    _warn_if_dirty(not run.paper)
    if args.scheduler:
        from replication.experiment.cluster import ClusterError, connect

        try:  # refused here, in one line, before any notebook starts
            with connect(args.scheduler):
                pass
        except ClusterError as err:
            print(f"[reproduce] {err}", file=sys.stderr)
            return 1
        return _side_by_side(todo, run, args.scheduler)
    committed = committed_headlines() if run.paper else {}
    times: dict[str, float] = {}
    at_start = stored_chunks(run.data)  # > 0: this run resumes a store (`times.resumed`)
    known = {p.stem for p in notebooks()}
    for notebook in todo:
        if (seconds := _one(notebook, run)) is None:
            return 1
        times[notebook.stem] = seconds
        record_times({notebook.stem: seconds}, run, {}, known, at_start)  # kept if a later one fails
    report = write_report(committed, FIGURES) if run.paper and not args.only else {}
    record_times(times, run, report, known, at_start)
    _where(run, times, reported=bool(report))
    return 0


def _one(notebook: Path, run: Plan) -> float | None:
    """Run one notebook of `run` in sequence, publishing its copy at paper scale: its seconds,
    or None after saying, in one line, why it failed."""
    from jupyter_client.kernelspec import NoSuchKernel
    from papermill.exceptions import PapermillExecutionError

    params = run.parameters.get(notebook.stem, {})
    output = executed_path(run.data, notebook.stem)
    print(f"[reproduce] {notebook.name} {params or '(paper scale)'} ...", flush=True)
    start = time.perf_counter()
    try:
        execute_notebook(notebook, params, output)
    except PapermillExecutionError as err:
        print(f"[reproduce] FAILED: {notebook.name}, cell {err.exec_count} "
              f"({err.ename}: {err.evalue}).\n  The executed copy with the traceback: {output}",
              file=sys.stderr)
        return None
    except NoSuchKernel:
        print(f"[reproduce] no Jupyter kernel named {KERNEL!r}: run `make reproduce`, which "
              "registers it", file=sys.stderr)
        return None
    seconds = time.perf_counter() - start
    print(f"[reproduce] {notebook.name} done in {seconds:.0f} s -> {output}")
    if run.paper:  # a smoke run never replaces the paper-scale copy a reader opens
        print(f"[reproduce] published -> {publish(output, FIGURES / 'notebooks' / notebook.name)}")
    return seconds


def depends() -> dict[str, tuple[str, ...]]:
    """notebook -> the notebooks whose outputs it reads: a study's notebook reads the evidence
    of the studies it declares as inputs (`Study.inputs`); every other notebook reads only its
    own. On a cluster a notebook starts once those of this run it reads are done, the others
    side by side; on one machine all run in name order."""
    from replication.studies import studies, study_spec

    found = {}
    for name in studies():
        study = study_spec(name)
        if study.inputs and study.notebook:
            found[study.notebook] = tuple(study_spec(i).notebook for i in study.inputs)
    return found


DEPENDS = depends()
"""`depends()` of the registered studies."""


def _side_by_side(todo: list[Path], run: Plan, address: str) -> int:
    """Run `todo` on the cluster at `address`, each notebook as soon as the ones it reads
    (`DEPENDS`) are done. Their times are printed, not recorded: the committed times are those
    of one machine's runs in sequence."""
    from concurrent.futures import FIRST_COMPLETED, wait

    from papermill.exceptions import PapermillExecutionError

    waiting, running, times = {p.stem: p for p in todo}, {}, {}
    start = time.perf_counter()
    with _notebook_pool(len(todo)) as pool:
        while waiting or running:
            for name in [n for n in waiting if all(d not in waiting and d not in running.values()
                                                   for d in DEPENDS.get(n, ()))]:
                notebook = waiting.pop(name)
                output = executed_path(run.data, name)
                params = {**run.parameters.get(name, {}), **_scheduler(name, address)}
                print(f"[reproduce] {notebook.name} started on {address}", flush=True)
                running[pool.submit(_timed, notebook, params, output)] = name
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                name = running.pop(future)
                try:
                    times[name] = future.result()
                except PapermillExecutionError as err:
                    print(f"[reproduce] FAILED: {name}.ipynb, cell {err.exec_count} "
                          f"({err.ename}: {err.evalue}); the others finish", file=sys.stderr)
                    waiting = {n: p for n, p in waiting.items() if name not in DEPENDS.get(n, ())}
                    continue
                print(f"[reproduce] {name}.ipynb done in {times[name]:.0f} s", flush=True)
                if run.paper:
                    publish(executed_path(run.data, name), FIGURES / "notebooks" / f"{name}.ipynb")
    print(f"[reproduce] {len(times)} of {len(todo)} notebooks side by side on {address} in "
          f"{(time.perf_counter() - start) / 60:.1f} min (wall)")
    return 0 if len(times) == len(todo) else 1


def _notebook_pool(size: int) -> Any:
    """Where side-by-side notebooks run: a process each, not a thread, because papermill starts
    a kernel in its notebook's folder by changing the process's working directory, which
    threads would share (a kernel could start in another notebook's directory)."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    return ProcessPoolExecutor(max_workers=size, mp_context=get_context("spawn"))


def _timed(notebook: Path, params: dict, output: Path) -> float:
    start = time.perf_counter()
    execute_notebook(notebook, params, output, progress=False)
    return time.perf_counter() - start


def _scheduler(notebook: str, address: str) -> dict[str, str]:
    """The ``scheduler`` parameter for `notebook` when it declares one and `address` is set."""
    from replication.tools.notebook import _literal_defaults, _parameters_cell

    if not address or "scheduler" not in _literal_defaults(_parameters_cell(notebook)):
        return {}
    return {"scheduler": address}


def _where(run: Plan, times: dict[str, float], reported: bool) -> None:
    """Where this run's outputs are, for the last lines of the command (the reproduction
    report only where this run wrote it)."""
    data, figures, quick = run.data, run.figures, not run.paper
    count = f"{len(times)} notebook{'' if len(times) == 1 else 's'}"
    print(f"[reproduce] {count} in {sum(times.values()) / 60:.1f} min. Figures and "
          f"tables: {figures}/; executed copies: {data / 'executed'}/"
          + ("" if quick else f" (published in {FIGURES / 'notebooks'}/); wall times: "
             f"{FIGURES / 'reproduce_times.md'}")
          + (f"; reproduction report: {FIGURES / 'reproduction_report.md'}" if reported else ""))


if __name__ == "__main__":
    sys.exit(main())
