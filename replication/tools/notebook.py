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
from dataclasses import dataclass
from typing import Any, Callable

__all__ = ["check_parameters", "QUICK_ENV", "quick_parameters", "Rule", "rules", "check_rules",
           "smallest", "SCALE"]

INJECTED_HEADER = "# Parameters"
QUICK_ENV = "COVERAGE_DRL_QUICK"


def quick_parameters() -> dict[str, dict]:
    """notebook stem -> its smoke-scale parameters (``notebooks/quick.json``)."""
    from replication.experiment.paths import NOTEBOOKS

    path = NOTEBOOKS / "quick.json"
    return json.loads(path.read_text()) if path.exists() else {}


def _parameters_cell(notebook: str) -> str:
    """The source of the cell tagged ``parameters`` in ``notebooks/<notebook>.ipynb``."""
    from replication.experiment.paths import NOTEBOOKS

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


@dataclass(frozen=True)
class Rule:
    """The range of one notebook parameter, checked by `check_rules` before anything runs.

    A bound (``minimum``, ``maximum``) is a number, another parameter's name, or a function of
    all parameters; ``choices`` are the allowed values (for a list, its allowed items);
    ``first`` a list's required first item; ``multiple_of`` another parameter's name."""

    minimum: Any = None
    """The smallest allowed value."""
    maximum: Any = None
    """The largest allowed value."""
    choices: tuple | None = None
    """The allowed values, or a list parameter's allowed items (then non-empty, no repeats)."""
    first: Any = None
    """A list parameter's required first item."""
    contains: Any = None
    """An item a list parameter must hold."""
    multiple_of: str | None = None
    """The parameter whose multiple this one must be."""
    why: str = ""
    """Why the rule holds, said with a refusal."""


def _bound(bound: Any, params: dict) -> Any:
    if callable(bound):
        return bound(params)
    return params[bound] if isinstance(bound, str) else bound


def _violation(name: str, rule: Rule, params: dict) -> str | None:
    value = params[name]
    low, high = _bound(rule.minimum, params), _bound(rule.maximum, params)
    if low is not None and value < low:
        return f"{name}={value!r} is below its minimum {low}"
    if high is not None and value > high:
        return f"{name}={value!r} is above its maximum {high}"
    if rule.multiple_of and value % params[rule.multiple_of]:
        return f"{name}={value!r} is not a multiple of {rule.multiple_of}={params[rule.multiple_of]}"
    if rule.choices is not None and isinstance(value, list):
        if not value or set(value) - set(rule.choices) or len(set(value)) != len(value):
            return f"{name}={value!r} must be distinct items among {list(rule.choices)}"
    elif rule.choices is not None and value not in rule.choices:
        return f"{name}={value!r} must be one of {list(rule.choices)}"
    if rule.first is not None and value[:1] != [rule.first]:
        return f"{name}={value!r} must start with {rule.first!r}"
    if rule.contains is not None and rule.contains not in value:
        return f"{name}={value!r} must hold {rule.contains!r}"
    return None


def check_rules(params: dict, notebook: str) -> None:
    """Refuse `params` that break one of the notebook's `rules`, naming the parameter, the value,
    the bound and why, before anything is trained."""
    for name, rule in rules(notebook).items():
        problem = _violation(name, rule, params)
        if problem:
            raise ValueError(problem + (f": {rule.why}" if rule.why else ""))


def _longest(tasks: list[str]) -> int:
    from replication.envs.registry import env_spec

    return max(env_spec(t).longest_episode for t in tasks) + 1


def rules(notebook: str) -> dict[str, Rule]:
    """Each notebook's parameter ranges: the one place they are declared (the guard applies
    them; the notebook tests run every notebook at the smallest values they allow)."""
    from replication.envs.adapters import CLASSIC_IDS, HIGHWAY_IDS
    from replication.experiment.config import METHODS, REFERENCES
    from replication.analysis.stats import MIN_BOOTSTRAP_RUNS
    from replication.coverage import MODES
    from replication.protocol import CONFIRMATORY_SEEDS
    from replication.protocol2 import SEEDS

    runs = Rule(minimum=2, why="intervals over runs need at least 2 runs per method")
    batch = {"k": Rule(minimum=1), "episodes": Rule(minimum="k", why="a run needs one batch of "
                                                   "k episodes for APC")}
    refs = Rule(choices=REFERENCES, first="box", why="the figures use the box map")
    methods = Rule(choices=METHODS, first="baseline", why="the baseline is the control")
    known: dict[str, dict[str, Rule]] = {
        "00_apc": {"k": Rule(minimum=1), "episodes": Rule(minimum="k", multiple_of="k",
                                                          why="batches of k episodes"),
                   "max_embedded": Rule(minimum=10), "reference_states": Rule(minimum=10)},
        "01_cartpole": {"runs": runs, **batch, "references": refs, "mode": Rule(choices=MODES),
                        "figure_seed": Rule(minimum="seed", maximum=lambda p: p["seed"] + p["runs"] - 1,
                                            why="the figures show one of the runs' seeds"),
                        "fit_size_methods": methods, "fit_size_seeds": Rule(minimum=2),
                        "fit_tsne_seeds": Rule(minimum=1), "eval_episodes": Rule(minimum=1),
                        "eval_grid": Rule(minimum=1)},
        "02_highway": {"runs": runs, **batch, "references": refs, "mode": Rule(choices=MODES),
                       "env_id": Rule(choices=tuple(sorted(HIGHWAY_IDS)))},
        "03_learners": {**{name: runs for name in ("paper_runs", "main_runs", "grid_runs",
                                                   "tuning_runs")},
                        "methods": methods, "episodes": Rule(minimum=1),
                        "eval_every": Rule(minimum=1), "step_eval_every": Rule(minimum=1),
                        **{name: Rule(minimum=lambda p: _longest(["cartpole"]) - 1,
                                      why="a run must have room for CartPole's longest episode")
                           for name in ("step_budget", "zoo_steps")}},
        "04_beyond": {"runs": runs, "tasks": Rule(choices=tuple(CLASSIC_IDS)), "methods": methods,
                      "k_steps": Rule(minimum=lambda p: _longest(p["tasks"]),
                                      why="a batch must outlast the tasks' longest episode"),
                      "env_steps": Rule(minimum=lambda p: p["k_steps"] if p["env_steps"] else 0,
                                        why="0 (the zoo's budget) or at least one batch"),
                      "eval_every_steps": Rule(minimum=1),
                      "eval_episodes": Rule(minimum=1),
                      "apc_modes": Rule(choices=MODES, contains="reference",
                                        why="the tables use the pooled map")},
        "05_verdict": {"runs": Rule(minimum=MIN_BOOTSTRAP_RUNS,
                                    maximum=len(CONFIRMATORY_SEEDS),
                                    why="the intervals need 10 seeds; the protocol has 50 fresh ones"),
                       "k": Rule(minimum=10, why="a batch must hold enough states for a t-SNE fit"),
                       "episodes": Rule(minimum="k", why="a run needs one batch of k episodes"),
                       "eval_every": Rule(minimum=1, maximum="episodes"),
                       **{name: Rule(minimum=1) for name in (
                           "map_seeds", "selection_episodes", "fresh_episodes", "early_episodes",
                           "permutations", "resamples")},
                       **{name: Rule(minimum=50) for name in (
                           "per_batch_fit_states", "map_states", "lattice_states",
                           "states_per_batch")}},
        "06_agent_coverage": {
            "runs": Rule(minimum=MIN_BOOTSTRAP_RUNS, maximum=len(SEEDS),
                         why="the intervals need 10 seeds; the protocol has 50 fresh ones"),
            "k": Rule(minimum=10, why="a batch must hold enough states for a t-SNE fit"),
            "episodes": Rule(minimum="k", why="a run needs one batch of k episodes"),
            "eval_every": Rule(minimum=1, maximum="episodes"),
            "sensitivity_seeds": Rule(minimum=MIN_BOOTSTRAP_RUNS, maximum="runs",
                                      why="the sensitivity intervals need 10 of the runs' seeds"),
            "min_step": Rule(minimum=0),
            **{name: Rule(minimum=1) for name in (
                "selection_episodes", "fresh_episodes", "permutations", "resamples")},
            **{name: Rule(minimum=50) for name in (
                "per_batch_fit_states", "lattice_states", "states_per_batch")}},
    }
    return known[notebook]


SCALE = ("runs", "paper_runs", "main_runs", "grid_runs", "tuning_runs", "episodes", "k",
         "env_steps", "k_steps", "step_budget", "zoo_steps", "map_seeds", "map_states",
         "per_batch_fit_states", "lattice_states", "states_per_batch")
"""The parameters that set a notebook's scale (how many runs, how long, how often measured)."""


def smallest(notebook: str, params: dict) -> dict[str, Any]:
    """`params` (over the notebook's defaults) with each `SCALE` parameter at its minimum,
    bounds that name other parameters resolved in declaration order (``k`` before
    ``episodes``): the smallest scale the guard accepts."""
    out = {**_literal_defaults(_parameters_cell(notebook)), **params}
    for name, rule in rules(notebook).items():
        if name in SCALE and rule.minimum is not None:
            out[name] = _bound(rule.minimum, out)
    return {name: out[name] for name in {**params, **{n: 0 for n in rules(notebook) if n in SCALE}}}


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
    params = {name: namespace[name] for name in known}
    if notebook is not None:
        check_rules(params, notebook)
    return params
