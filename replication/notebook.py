"""Parameter checking for papermill-parameterized notebooks.

Papermill injects a cell headed ``# Parameters`` after the cell tagged ``parameters`` and does not
check names, so a typo (``episode=10`` for ``episodes=10``) would silently run the defaults. The
cell after the parameters calls `check_parameters(globals())`, which reads the kernel's input
history: the cell before it is papermill's injected cell (if any) and the one before that the
notebook's own parameters cell. Unknown names, and values of another type than the default, stop
the notebook with a ValueError naming them.

**Smoke scale without papermill** (``pytest --nbval-lax notebooks/``, or JupyterLab): with the
environment variable ``COVERAGE_DRL_QUICK=1`` the guard sets every parameter that papermill did
not inject to the notebook's smoke-scale value from ``notebooks/quick.json`` (the values of
``make reproduce QUICK=1``, which also send outputs to ``data/quick`` and ``figures/quick``).
Values papermill injected still win.
"""

from __future__ import annotations

import ast
import json
import os
from typing import Any

__all__ = ["check_parameters", "QUICK_ENV", "quick_parameters"]

INJECTED_HEADER = "# Parameters"
QUICK_ENV = "COVERAGE_DRL_QUICK"


def quick_parameters() -> dict[str, dict]:
    """notebook stem -> its smoke-scale parameters (``notebooks/quick.json``)."""
    from replication.paths import NOTEBOOKS

    path = NOTEBOOKS / "quick.json"
    return json.loads(path.read_text()) if path.exists() else {}


def _parameters_cell(notebook: str) -> str:
    """The source of the cell tagged ``parameters`` in ``notebooks/<notebook>.ipynb``."""
    from replication.paths import NOTEBOOKS

    cells = json.loads((NOTEBOOKS / f"{notebook}.ipynb").read_text())["cells"]
    tagged = [c for c in cells if "parameters" in c.get("metadata", {}).get("tags", [])]
    if len(tagged) != 1:
        raise ValueError(f"{notebook}.ipynb needs exactly one cell tagged 'parameters'")
    return "".join(tagged[0]["source"])


def _apply_quick(namespace: dict, notebook: str | None, known: list[str],
                 injected: list[str]) -> None:
    if os.environ.get(QUICK_ENV, "") in ("", "0"):
        return
    if notebook is None:
        raise ValueError(f"{QUICK_ENV} is set but check_parameters was not told the notebook")
    values = quick_parameters().get(notebook)
    if values is None:
        raise ValueError(f"{QUICK_ENV} is set but notebooks/quick.json has no {notebook!r}")
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f"notebooks/quick.json sets unknown parameter(s) {unknown} of {notebook}")
    namespace.update({k: v for k, v in values.items() if k not in injected})


def _assigned(source: str) -> list[str]:
    names = []
    for node in ast.parse(source).body:
        targets = node.targets if isinstance(node, ast.Assign) else (
            [node.target] if isinstance(node, (ast.AnnAssign, ast.AugAssign)) else []
        )
        for target in targets:
            if isinstance(target, ast.Name):
                names.append(target.id)
    return names


def _literal_defaults(source: str) -> dict[str, Any]:
    """name -> value of the cell's assignments whose value is a literal."""
    out = {}
    for node in ast.parse(source).body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(
            node.targets[0], ast.Name
        ):
            try:
                out[node.targets[0].id] = ast.literal_eval(node.value)
            except ValueError:
                pass
    return out


def _compatible(default: Any, value: Any) -> bool:
    if default is None or value is None:
        return True
    if isinstance(default, bool) or isinstance(value, bool):
        return isinstance(default, bool) and isinstance(value, bool)
    if isinstance(default, float) and isinstance(value, int):
        return True
    return isinstance(value, type(default))


def check_parameters(namespace: dict, history: list[str] | None = None,
                     notebook: str | None = None) -> dict[str, Any]:
    """The notebook's parameters (name -> value) after papermill's injection, or a ValueError.

    `history` is the kernel's input history (IPython's ``In``), read from `namespace` by default;
    `notebook` (its stem, e.g. ``"01_cartpole"``) finds its smoke-scale values (`QUICK_ENV`).
    """
    if history is None:
        history = list(namespace.get("In", []))
    if len(history) < 2 and notebook is not None:
        # no input history (nbval runs cells without it): nothing was injected, and the
        # parameters cell is read from the notebook file itself
        injected, own = "", _parameters_cell(notebook)
    elif len(history) < 2:
        raise ValueError("check_parameters must run in the cell right after the parameters cell")
    elif history[-2].lstrip().startswith(INJECTED_HEADER) and len(history) >= 3:
        injected, own = history[-2], history[-3]
    else:
        injected, own = "", history[-2]
    known = _assigned(own)
    if not known:
        raise ValueError("the cell before check_parameters assigns no parameters")
    injected_names = _assigned(injected)
    unknown = sorted(set(injected_names) - set(known))
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {unknown}; this notebook takes {sorted(known)}"
        )
    _apply_quick(namespace, notebook, known, injected_names)
    # the defaults, re-evaluated from the parameters cell, to check the injected types
    defaults = _literal_defaults(own)
    for name in injected_names:
        if name in defaults and not _compatible(defaults[name], namespace[name]):
            raise ValueError(
                f"parameter {name}={namespace[name]!r} has type {type(namespace[name]).__name__}, "
                f"expected {type(defaults[name]).__name__} like its default {defaults[name]!r}"
            )
    return {name: namespace[name] for name in known}
