"""pytest plugin for ``make test``'s notebook step (``-p tests.notebook_groups``): with
pytest-xdist's ``--dist loadgroup``, each notebook's cells run on one worker, and notebooks that
read one another's outputs (`replication.tools.reproduce.DEPENDS`) on the same worker in name
order, so a study never reads an input that is still being written."""

from __future__ import annotations

import pytest


def groups(stems, depends: dict[str, tuple[str, ...]]) -> dict[str, str]:
    """stem -> its group: the first name (in order) of the notebooks it is linked to by reading
    or being read, directly or not; a notebook linked to none is a group of its own."""
    parent = {s: s for s in stems}

    def root(s: str) -> str:
        while parent[s] != s:
            s = parent[s]
        return s

    for stem, reads in depends.items():
        for read in reads:
            if stem in parent and read in parent:
                a, b = sorted((root(stem), root(read)))
                parent[b] = a
    return {s: root(s) for s in stems}


@pytest.hookimpl(tryfirst=True)  # before xdist reads the groups off the items
def pytest_collection_modifyitems(items) -> None:
    from replication.tools.reproduce import DEPENDS

    notebooks = sorted({item.path.stem for item in items if item.path.suffix == ".ipynb"})
    group = groups(notebooks, DEPENDS)
    for item in items:
        if item.path.suffix == ".ipynb":
            item.add_marker(pytest.mark.xdist_group(group[item.path.stem]))
