"""Parameter checking for papermill-parameterized notebooks.

Papermill injects a cell headed ``# Parameters`` after the cell tagged ``parameters`` and does not
check names, so a typo (``episode=10`` for ``episodes=10``) would silently run the defaults. The
cell after the parameters calls `check_parameters(globals())`, which reads the kernel's input
history: the cell before it is papermill's injected cell (if any) and the one before that the
notebook's own parameters cell. Unknown names, and values of another type than the default, stop
the notebook with a ValueError naming them.

**Smoke scale without papermill** (``pytest --nbval-lax notebooks/``, or JupyterLab): with the
environment variable ``COVERAGE_DRL_QUICK=1`` the guard sets every parameter that papermill did
not inject to the notebook's smoke-scale value, the ``quick`` value its parameters cell declares
beside the default (`declarations`; the values of ``make reproduce QUICK=1``, which also send
outputs to ``data/quick`` and ``figures/quick``). With ``COVERAGE_DRL_QUICK=smallest`` they are
the smallest scale the guard accepts instead (`smallest`, over the tests' ``tiny`` values; what
``make test``'s nbval runs, so each declared minimum is shown to run to the end), into the same
folders. Values papermill injected still win.
"""

from __future__ import annotations

import ast
import json
import os
import re
from dataclasses import dataclass
from typing import Any

__all__ = ["check_parameters", "QUICK_ENV", "SMALLEST", "quick_parameters", "Rule", "rules", "check_rules",
           "smallest", "SCALE", "declarations", "scale_values", "bound_names", "ANNOTATION",
           "QUICK_DIRS"]

INJECTED_HEADER = "# Parameters"
QUICK_ENV = "COVERAGE_DRL_QUICK"
SMALLEST = "smallest"
"""`QUICK_ENV`'s value for the smallest accepted scale rather than the smoke scale."""


def quick_parameters() -> dict[str, dict]:
    """notebook stem -> its smoke-scale parameters: the ``quick`` values its parameters cell
    declares (`declarations`), outputs under `QUICK_DIRS`."""
    from replication.experiment.paths import NOTEBOOKS

    return {path.stem: {**scale_values(path.stem, "quick"), **QUICK_DIRS}
            for path in sorted(NOTEBOOKS.glob("[0-9]*.ipynb"))}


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
        raise ValueError(f"{QUICK_ENV} is set but there is no notebook {notebook!r}")
    if os.environ[QUICK_ENV] == SMALLEST:
        values = smallest(notebook, {**values, **scale_values(notebook, "tiny")})
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f"{notebook}'s quick values set unknown parameter(s) {unknown}")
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
    def depends(rule: Rule) -> bool:  # on other parameters: checked after those
        return bool(rule.multiple_of) or callable(rule.minimum) or callable(rule.maximum)

    for name, rule in sorted(rules(notebook).items(), key=lambda item: depends(item[1])):
        problem = _violation(name, rule, params)
        if problem:
            raise ValueError(problem + (f": {rule.why}" if rule.why else ""))


ANNOTATION = re.compile(r"\{(?P<body>[^{}]*)\}\s*$")
"""A parameter's declaration beside its default, at the end of its comment in the parameters
cell: ``{quick: 4, tiny: 2, min: 2, max: runs, choices: METHODS, first: "baseline",
contains: "reference", multiple_of: "k", why: "..."}``, every key optional. ``quick`` and ``tiny``
are its smoke-scale and test values (literals); the bounds are Python expressions over the other
parameters (by name) and `BOUND_NAMES`."""

QUICK_DIRS = {"data_dir": "../data/quick", "figures_dir": "../figures/quick"}
"""Where a smoke-scale run of any notebook writes (`quick_parameters`)."""

RULE_KEYS = ("min", "max", "choices", "first", "contains", "multiple_of", "why")


def _longest(tasks: list[str]) -> int:
    """The longest episode, in env steps, of any of the registered `tasks`."""
    from replication.envs.registry import env_spec

    return max(env_spec(t).longest_episode for t in tasks)


def bound_names() -> dict[str, Any]:
    """The names a declaration's bounds may use besides the parameters: the registered sets
    and the statistics' and protocols' constants."""
    from replication.analysis.stats import MIN_BOOTSTRAP_RUNS
    from replication.coverage import MODES
    from replication.envs.adapters import CLASSIC_IDS, HIGHWAY_IDS
    from replication.experiment.config import METHODS, REFERENCES

    return {"MIN_BOOTSTRAP_RUNS": MIN_BOOTSTRAP_RUNS, "MODES": tuple(MODES),
            "CLASSIC_IDS": tuple(CLASSIC_IDS), "HIGHWAY_IDS": tuple(sorted(HIGHWAY_IDS)),
            "METHODS": tuple(METHODS), "REFERENCES": tuple(REFERENCES),
            "longest": _longest, "len": len, "max": max, "min": min}


def _as_keywords(body: str) -> str:
    """``quick: 4, min: k`` as ``quick=4, min=k``: a name followed by a colon outside any
    bracket becomes a keyword (tokens, so that colons inside strings stay)."""
    import io
    import tokenize

    tokens = list(tokenize.generate_tokens(io.StringIO(body).readline))
    depth, out = 0, []
    for tok, after in zip(tokens, tokens[1:] + tokens[-1:]):
        if tok.type == tokenize.OP and tok.string in "([{":
            depth += 1
        elif tok.type == tokenize.OP and tok.string in ")]}":
            depth -= 1
        if (tok.type == tokenize.OP and tok.string == ":" and depth == 0
                and out and out[-1][0] == tokenize.NAME):
            out.append((tokenize.OP, "="))
        else:
            out.append((tok.type, tok.string))
    return tokenize.untokenize(out).strip()


def declarations(notebook: str) -> dict[str, dict[str, str]]:
    """parameter -> key -> the source of its value, from the annotations of the notebook's
    parameters cell (`ANNOTATION`), in declaration order."""
    import io
    import tokenize

    source = _parameters_cell(notebook)
    comments = {tok.start[0]: tok.string for tok in
                tokenize.generate_tokens(io.StringIO(source).readline)
                if tok.type == tokenize.COMMENT}
    out: dict[str, dict[str, str]] = {}
    for node in ast.parse(source).body:
        if not (isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name)):
            continue
        found = ANNOTATION.search(comments.get(node.lineno, ""))
        if not found:
            continue
        text = f"dict({_as_keywords(found['body'])})"
        call = ast.parse(text, mode="eval").body
        keys = {k.arg: ast.get_source_segment(text, k.value) for k in call.keywords}
        unknown = set(keys) - set(RULE_KEYS) - {"quick", "tiny"}
        if unknown:
            raise ValueError(f"{notebook}: parameter {node.targets[0].id} declares unknown "
                             f"key(s) {sorted(unknown)}; known: {['quick', 'tiny', *RULE_KEYS]}")
        out[node.targets[0].id] = keys
    return out


def _value(expression: str, names: dict, params: dict | None = None) -> Any:
    return eval(expression, {"__builtins__": {}}, {**names, **(params or {})})  # noqa: S307


def _bound_of(expression: str | None, names: dict) -> Any:
    """A bound: its value where it names no parameter, else a function of the parameters."""
    if expression is None:
        return None
    try:
        return _value(expression, names)
    except NameError:
        return lambda params, e=expression: _value(e, names, params)


def _study(notebook: str) -> Any:
    """The registered study `notebook` measures, or None (`replication.studies`)."""
    from replication.studies import study_of_notebook

    return study_of_notebook(notebook)


def rules(notebook: str) -> dict[str, Rule]:
    """The notebook's parameter ranges: a study's notebook's from its `Study.parameters`, every
    other notebook's from its parameters cell (`declarations`); the one place each is declared
    (the guard applies them; the notebook tests run every notebook at the smallest values they
    allow)."""
    study = _study(notebook)
    if study is not None:
        return {p.name: Rule(minimum=p.minimum, maximum=p.maximum, why=p.why)
                for p in study.parameters if p.minimum is not None or p.maximum is not None}
    out, names = {}, bound_names()
    for name, keys in declarations(notebook).items():
        if not set(keys) & (set(RULE_KEYS) - {"why"}):
            continue
        fixed = {key: _value(keys[key], names) for key in ("choices", "first", "contains",
                                                           "multiple_of", "why") if key in keys}
        out[name] = Rule(minimum=_bound_of(keys.get("min"), names),
                         maximum=_bound_of(keys.get("max"), names),
                         choices=tuple(fixed["choices"]) if "choices" in fixed else None,
                         first=fixed.get("first"), contains=fixed.get("contains"),
                         multiple_of=fixed.get("multiple_of"), why=fixed.get("why", ""))
    return out


def scale_values(notebook: str, which: str) -> dict[str, Any]:
    """The notebook's ``quick`` or ``tiny`` values (a study's from its spec, others from
    `declarations`)."""
    if which not in ("quick", "tiny"):
        raise ValueError(f"which must be 'quick' or 'tiny', got {which!r}")
    study = _study(notebook)
    if study is not None:
        return study.scale_values(which)
    return {name: ast.literal_eval(keys[which]) for name, keys in declarations(notebook).items()
            if which in keys}


SCALE = ("runs", "paper_runs", "main_runs", "grid_runs", "tuning_runs", "episodes", "k",
         "env_steps", "k_steps", "step_budget", "zoo_steps", "map_seeds", "map_states",
         "per_batch_fit_states", "lattice_states", "states_per_batch")
"""The parameters that set a notebook's scale (how many runs, how long, how often measured)."""


def smallest(notebook: str, params: dict) -> dict[str, Any]:
    """`params` (over the notebook's defaults) with each `SCALE` parameter at its minimum,
    bounds that name other parameters resolved until none changes (``k`` before ``episodes``,
    whatever the order of declaration): the smallest scale the guard accepts."""
    out = {**_literal_defaults(_parameters_cell(notebook)), **params}
    scale = {n: r for n, r in rules(notebook).items() if n in SCALE and r.minimum is not None}
    for _ in range(len(scale) + 1):
        before = dict(out)
        for name, rule in scale.items():
            out[name] = _bound(rule.minimum, out)
        if out == before:
            break
    else:
        raise ValueError(f"{notebook}: the minimums of {sorted(scale)} do not settle")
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
