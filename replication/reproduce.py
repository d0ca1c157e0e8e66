"""Run every notebook through papermill: ``python -m replication.reproduce [--quick] [--only NAME]``.

Notebooks run in name order from ``notebooks/``. Each executed copy is saved beside its data, in
``data/<notebook>/executed.ipynb``, never over the committed notebook. ``--quick`` passes the
smoke-scale parameters of ``notebooks/quick.json``, which also send every output to
``data/quick/`` and ``figures/quick/`` so that a smoke run never replaces paper-scale results.
The first failing notebook stops the run with exit status 1, naming the notebook and the failing
cell; results already written stay as they are (every write is atomic).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
NOTEBOOKS = REPO / "notebooks"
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


def quick_parameters() -> dict[str, dict]:
    path = NOTEBOOKS / "quick.json"
    return json.loads(path.read_text()) if path.exists() else {}


def run(notebook: Path, parameters: dict, output: Path, kernel: str = KERNEL) -> None:
    import papermill

    output.parent.mkdir(parents=True, exist_ok=True)
    papermill.execute_notebook(
        str(notebook), str(output), parameters=parameters, kernel_name=kernel,
        cwd=str(notebook.parent), progress_bar=False, log_output=False,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smoke-scale parameters")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="run only these notebooks")
    args = parser.parse_args(argv)
    from jupyter_client.kernelspec import NoSuchKernel
    from papermill.exceptions import PapermillExecutionError

    quick = quick_parameters() if args.quick else {}
    todo = notebooks(args.only)
    if not todo:
        print("no notebooks to run")
        return 0
    for notebook in todo:
        params = quick.get(notebook.stem, {})
        output = REPO / "data" / ("quick" if args.quick else "") / notebook.stem / "executed.ipynb"
        print(f"[reproduce] {notebook.name} {params or '(paper scale)'} ...", flush=True)
        start = time.perf_counter()
        try:
            run(notebook, params, output)
        except PapermillExecutionError as err:
            print(
                f"[reproduce] FAILED: {notebook.name}, cell {err.exec_count} "
                f"({err.ename}: {err.evalue}).\n  The executed copy with the traceback: {output}",
                file=sys.stderr,
            )
            return 1
        except NoSuchKernel:
            print(f"[reproduce] no Jupyter kernel named {KERNEL!r}: run `make reproduce`, which "
                  "registers it", file=sys.stderr)
            return 1
        print(f"[reproduce] {notebook.name} done in {time.perf_counter() - start:.0f} s -> {output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
