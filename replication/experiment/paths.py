"""Where things live: the one definition of the repository's folders and of the layout of ``data/``.

Layout of a data folder (``data/`` for paper scale, ``data/quick/`` for smoke runs)::

    <data>/runs/            the results store (`replication.experiment.store`): trained runs, APC, reference maps
    <data>/summaries/<name>/  what a notebook computed from the store (headline.json, heldout.json, ...)
    <data>/executed/<notebook>.ipynb   the executed copy of each notebook (`make reproduce`)
    <data>/reproduce.json   wall times of the latest `make reproduce` and its reproduction report

Only the store is a cache keyed by config and code; summaries and executed notebooks are outputs
rewritten by every run.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["REPO", "DATA", "FIGURES", "NOTEBOOKS", "store_root", "summary_dir", "executed_path"]

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "data"
FIGURES = REPO / "figures"
NOTEBOOKS = REPO / "notebooks"


def store_root(data_dir: str | Path = DATA) -> Path:
    """The results store inside a data folder."""
    return Path(data_dir) / "runs"


def summary_dir(data_dir: str | Path, name: str) -> Path:
    """The folder of one notebook's summaries (``cartpole``, ``highway``, ``apc`` ...)."""
    return Path(data_dir) / "summaries" / name


def executed_path(data_dir: str | Path, notebook: str) -> Path:
    """Where `make reproduce` keeps the executed copy of `notebook` (a stem like ``01_cartpole``)."""
    return Path(data_dir) / "executed" / f"{notebook}.ipynb"
