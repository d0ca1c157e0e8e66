"""Parameter checking for papermill-parameterized notebooks.

Papermill injects a cell headed ``# Parameters`` after the cell tagged ``parameters`` and does not
check names, so a typo (``episode=10`` for ``episodes=10``) would silently run the defaults. The
cell after the parameters calls `check_parameters(globals())`, which reads the kernel's input
history: the cell before it is papermill's injected cell (if any) and the one before that the
notebook's own parameters cell. Unknown names, and values of another type than the default, stop
the notebook with a ValueError naming them.
"""

from __future__ import annotations

import ast
from typing import Any

__all__ = ["check_parameters"]

INJECTED_HEADER = "# Parameters"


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


def check_parameters(namespace: dict, history: list[str] | None = None) -> dict[str, Any]:
    """The notebook's parameters (name -> value) after papermill's injection, or a ValueError.

    `history` is the kernel's input history (IPython's ``In``), read from `namespace` by default.
    """
    if history is None:
        history = list(namespace.get("In", []))
    if len(history) < 2:
        raise ValueError("check_parameters must run in the cell right after the parameters cell")
    previous = history[-2]
    if previous.lstrip().startswith(INJECTED_HEADER) and len(history) >= 3:
        injected, own = previous, history[-3]
    else:
        injected, own = "", previous
    known = _assigned(own)
    if not known:
        raise ValueError("the cell before check_parameters assigns no parameters")
    injected_names = _assigned(injected)
    unknown = sorted(set(injected_names) - set(known))
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {unknown}; this notebook takes {sorted(known)}"
        )
    # the defaults, re-evaluated from the parameters cell, to check the injected types
    defaults = _literal_defaults(own)
    for name in injected_names:
        if name in defaults and not _compatible(defaults[name], namespace[name]):
            raise ValueError(
                f"parameter {name}={namespace[name]!r} has type {type(namespace[name]).__name__}, "
                f"expected {type(defaults[name]).__name__} like its default {defaults[name]!r}"
            )
    return {name: namespace[name] for name in known}
