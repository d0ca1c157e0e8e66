"""The executed notebooks a reader opens: paper-scale copies kept beside the figures.

`make reproduce` at paper scale publishes each executed notebook as
``figures/notebooks/<notebook>.ipynb`` (`publish`), so that the repository's web page, JupyterLab
and `make site` show every figure, table and verdict of the committed code without a run. What
changes from run to run and says nothing is stripped (`strip`): papermill's timestamps and
per-cell durations (they stay in ``data/executed/`` for the times table), its paths, progress-bar
output (widgets and stderr) and widget state, so that a rerun on the same machine rewrites no byte
except where a number changed. The source notebooks in ``notebooks/`` stay without outputs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from replication.experiment.paths import FIGURES

__all__ = ["PUBLISHED", "strip", "publish", "published"]

PUBLISHED = FIGURES / "notebooks"
"""Where the paper-scale executed copies live (committed artefacts, like the figures)."""

WIDGET = "application/vnd.jupyter.widget-view+json"
"""The mime type of a widget's output (a tqdm bar): its model id is new on every run."""

KEPT_PAPERMILL = ("parameters", "default_parameters", "version")
"""Papermill's notebook metadata that says what ran (the rest is paths and times)."""


def _kept(output: dict[str, Any]) -> bool:
    if output.get("output_type") == "stream":
        return output.get("name") != "stderr"  # progress bars, warnings: not evidence
    return WIDGET not in output.get("data", {})


def strip(notebook: Any) -> Any:
    """`notebook` (an nbformat node, changed in place and returned) without what varies between
    runs of the same code: timestamps, durations, paths, kernel ids, widget outputs and state,
    stderr streams."""
    meta = notebook.metadata
    meta.pop("widgets", None)
    if "papermill" in meta:
        meta["papermill"] = {k: v for k, v in meta["papermill"].items() if k in KEPT_PAPERMILL}
    for cell in notebook.cells:
        cell.metadata.pop("papermill", None)
        cell.metadata.pop("execution", None)
        if cell.cell_type == "code":
            cell.outputs = [o for o in cell.outputs if _kept(o)]
    return notebook


def publish(executed: Path, target: Path | None = None) -> Path:
    """Write the stripped copy of the executed notebook `executed` to `target` (default
    ``figures/notebooks/<name>``), atomically; returns `target`."""
    import nbformat

    from replication.experiment.provenance import atomic_write

    target = target or PUBLISHED / Path(executed).name
    target.parent.mkdir(parents=True, exist_ok=True)
    notebook = strip(nbformat.read(executed, as_version=4))
    atomic_write(target, lambda tmp: nbformat.write(notebook, str(tmp)))
    return target


def published() -> list[Path]:
    """The published executed notebooks, in name order."""
    return sorted(PUBLISHED.glob("[0-9]*.ipynb"))
