"""A study, declared: one confirmatory experiment whose every choice is fixed in code before its
runs (`Study`), with its endpoints (`Endpoint`), its measurements beyond training (`Measure`),
the evidence files its table is rebuilt from (`EvidenceFile`) and its notebook's scales
(`Parameter`). The generic path reads nothing else: `replication.studies.run` trains and
measures, `.evidence` writes and reads, `.rows` tests, `.render` writes, `.publish` puts it all in
a study's folder, and ``make verify`` checks it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import pandas as pd

from replication.experiment.results import RunTables

__all__ = ["Endpoint", "Measure", "EvidenceFile", "Parameter", "Study", "Measured", "Evidence",
           "SCALES"]

SCALES = ("paper", "quick", "tiny")
"""The scales a study runs at: as fixed (``paper``), smoke scale (``quick``, `make reproduce
QUICK=1`) and the tests' (``tiny``). Only ``paper`` gives evidence."""


@dataclass(frozen=True)
class Endpoint:
    """One primary endpoint: a per-seed number compared between two methods.

    Example:

        >>> from replication.studies import study_spec
        >>> endpoint = study_spec("cartpole").endpoint("reward")  # an Endpoint
        >>> endpoint.family, endpoint.unit, endpoint.paper
        ('reward', 'return', 42.3)
    """

    key: str
    """Its column in the per-seed table."""
    family: str
    """Its Holm family (a key of `Study.families`)."""
    name: str
    """How tables name it."""
    question: str
    """The question its number answers."""
    unit: str
    """What its absolute difference is in (``percentage points``, ``cells``, ``return``...)."""
    value: Callable[["Measured", str], pd.Series] | None = None
    """``(measured, method) -> value per seed`` (index ``seed``); None where `paired` gives the
    compared values instead."""
    paper: float | None = None
    """The paper's reported increase, percent, where the study declared this endpoint a value of
    the paper's claim (compared on `Study.paper_comparison` only)."""
    higher_is_better: bool = True
    """False for a time to a threshold (fewer episodes is better)."""
    pooled: bool = False
    """Whether its value depends on every seed's states (a map pooled over runs): a sample of
    seeds cannot reproduce it, so ``make verify`` checks it through its inputs."""
    paired: Callable[["Evidence", tuple[str, str], list[int]], tuple] | None = None
    """``(evidence, (treatment, control), seeds) -> (t, c)``, each (maps, seeds), for an endpoint
    whose values depend on the comparison (the first study's balanced maps); None: the per-seed
    column."""


@dataclass(frozen=True)
class Measure:
    """A measurement of a study's runs beyond training and their APC pass.

    Example:

        >>> from replication.studies import study_spec
        >>> [(m.name, m.sample) for m in study_spec("cartpole").measures]  # balanced maps need every seed
        [('balanced', False), ('lattice', True)]
    """

    name: str
    """Where its result lands (``Measured.extra[name]``)."""
    run: Callable[..., Any]
    """``(measured so far, root, workers, progress) -> result``."""
    sample: bool = True
    """Whether a sample of seeds (``make verify``) measures it too: False where it needs every
    seed (a map pooled over runs) or no endpoint reads it (a sensitivity grid)."""


@dataclass(frozen=True)
class EvidenceFile:
    """A per-seed file committed beside a study's table (besides ``per_seed``).

    Example:

        >>> from replication.studies import study_spec
        >>> [f.name for f in study_spec("cartpole").evidence]  # beside per_seed.csv
        ['balanced', 'censoring']
    """

    name: str
    """The file's stem in the study's folder (``.csv``, with a ``.json`` sidecar)."""
    frame: Callable[["Measured", dict[str, pd.DataFrame]], pd.DataFrame]
    """``(measured, per-seed tables) -> the frame written``."""
    read: Callable[[pd.DataFrame, Any], Any] | None = None
    """``(frame, settings) -> what the rows need``; None: written for readers only."""
    added_after: str | None = None
    """Why the file was added after the study's results (an exploratory measure of the same
    runs), where it was; a committed folder without it reads as None, its texts left out, until
    a rerun writes it."""


@dataclass(frozen=True)
class Parameter:
    """One knob of a study's notebook, with its smoke and test values and its range.

    Example:

        >>> from replication.studies import study_spec
        >>> runs = study_spec("cartpole").parameters[0]  # a Parameter of its notebook
        >>> runs.name, runs.quick, runs.minimum
        ('runs', 10, 10)
    """

    name: str
    quick: Any = None
    """Its value at smoke scale (None: the default)."""
    tiny: Any = None
    """Its value at the tests' scale (None: the quick value)."""
    minimum: Any = None
    """A number, another parameter's name, or a function of every parameter."""
    maximum: Any = None
    """Likewise."""
    why: str = ""
    """Why the range holds, said with a refusal."""


def _no_texts(*_: Any) -> dict[str, str]:
    return {}


@dataclass(frozen=True)
class Study:
    """A confirmatory study: what it asks and everything that decides its numbers.

    Example:

        >>> from replication.studies import study_spec
        >>> study = study_spec("cartpole")  # a Study: everything fixed before its runs
        >>> study.seeds_text(study.settings), study.methods, [e.key for e in study.endpoints][:3]
        ('100-149', ('baseline', 'coverage', 'uniform'), ['apc_per_batch', 'apc_balanced', 'lattice'])
    """

    name: str
    """Its registered name (``make verify STUDY=name``)."""
    title: str
    """How headings name it."""
    question: str
    """The question it answers, in one line."""
    seeds: tuple[int, ...]
    """Its fresh seeds, never used by an earlier study or a choice of this one."""
    methods: tuple[str, ...]
    """The start methods trained on every seed."""
    comparisons: tuple[tuple[str, str], ...]
    """(treatment, control) pairs, each tested on every endpoint."""
    families: dict[str, str]
    """Holm family -> how tables name it; p-values are adjusted within a family."""
    endpoints: tuple[Endpoint, ...]
    """Every primary endpoint."""
    settings: Any
    """The settings as fixed: a frozen dataclass with ``seeds``, ``resamples``, ``permutations``,
    ``stat_seed``, ``train_config(method)`` and ``coverage()`` (the APC pass of every run)."""
    learner: str
    """How tables name its learner."""
    env: str
    """How tables name its env (and variant)."""
    how: Callable[[list, "Evidence"], str]
    """``(rows, evidence) -> how the table was computed``, said under it."""
    plain: Callable[[list, list, "Evidence"], str]
    """``(rows, equivalence rows, evidence) -> the study's verdict in plain sentences``."""
    texts: Callable[[list, list, "Evidence"], dict[str, str]] = _no_texts
    """Further texts its folder holds (file stem -> text), written from the same rows."""
    measures: tuple[Measure, ...] = ()
    """Measurements of its runs beyond training and their APC pass, in order."""
    evidence: tuple[EvidenceFile, ...] = ()
    """Per-seed files beside ``per_seed``."""
    extra_columns: dict[str, Callable[["Measured", str], pd.Series]] = field(default_factory=dict)
    """Per-seed columns of ``per_seed`` besides the endpoints (name -> value per seed)."""
    interval: str = "paired"
    """The interval of every row: ``paired`` (percentile bootstrap over seeds), ``crossed``
    (seeds and map seeds resampled independently, `stats.crossed_bootstrap`) or
    ``studentized`` (bootstrap-t over seeds, `stats.studentized_bootstrap`: the level it holds
    at 20 and 50 seeds, ``benchmarks/intervals_result.md``)."""
    margins: dict[str, float] = field(default_factory=dict)
    """Equivalence margins, percent, by endpoint (empty: no equivalence test)."""
    equivalence: tuple[str, str] | None = None
    """The comparison the equivalence test is about."""
    non_inferiority: dict[str, float] = field(default_factory=dict)
    """Non-inferiority margins, percent of the control, by endpoint (empty: no such test),
    tested on `paper_comparison`: the treatment at most this much worse."""
    paper_comparison: tuple[str, str] = ("coverage", "baseline")
    """The comparison the paper's numbers are about."""
    not_compared: dict[str, str] = field(default_factory=dict)
    """Endpoints whose declared `Endpoint.paper` is not compared, with the reason (a deviation
    from the study as declared, named in its table)."""
    alpha: float = 0.05
    """Family-wise error rate of each family (Holm)."""
    confidence: float = 0.95
    """Level of every row's interval."""
    notebook: str | None = None
    """The notebook that measures it (its tables say so)."""
    inputs: tuple[str, ...] = ()
    """The studies whose committed evidence it reads (from the same run's figures folder)."""
    parameters: tuple[Parameter, ...] = ()
    """Its notebook's knobs: each a field of `settings` (``runs``: how many of `seeds`, a
    ``map_seeds`` count: how many map seeds), with its smoke and test values."""

    def __post_init__(self) -> None:
        keys = [e.key for e in self.endpoints]
        if len(set(keys)) != len(keys):
            raise ValueError(f"study {self.name!r}: endpoint keys repeat: {keys}")
        unknown = {e.family for e in self.endpoints} - set(self.families)
        if unknown:
            raise ValueError(f"study {self.name!r}: endpoints of families {sorted(unknown)}, "
                             f"which are not among its families {list(self.families)}")
        methods = {m for pair in self.comparisons for m in pair}
        if not methods <= set(self.methods):
            raise ValueError(f"study {self.name!r} compares {sorted(methods - set(self.methods))}"
                             f", which it does not train (methods {self.methods})")
        if set(self.margins) - set(keys) or (self.margins and self.equivalence is None):
            raise ValueError(f"study {self.name!r}: margins {sorted(self.margins)} need an "
                             "equivalence comparison and must name its endpoints")
        if set(self.non_inferiority) - set(keys):
            raise ValueError(f"study {self.name!r}: non-inferiority margins name endpoints it "
                             f"lacks: {sorted(set(self.non_inferiority) - set(keys))}")
        if len(set(self.seeds)) != len(self.seeds) or len(self.seeds) < 2:
            raise ValueError(f"study {self.name!r}: seeds must be at least 2 distinct seeds")

    def endpoint(self, key: str) -> Endpoint:
        """The endpoint named `key`, or a ValueError naming the study's."""
        for e in self.endpoints:
            if e.key == key:
                return e
        raise ValueError(f"study {self.name!r} has no endpoint {key!r}; its endpoints: "
                         f"{[e.key for e in self.endpoints]}")

    def is_fixed(self, settings: Any) -> bool:
        """Whether `settings` are the study as fixed: only then are its rows confirmatory."""
        return settings == self.settings

    def scaled(self, parameters: dict[str, Any]) -> Any:
        """The settings at a notebook's `parameters`: ``runs`` takes the first that many seeds,
        an int for a tuple field (``map_seeds``) the first that many of it (or ``range(n)``
        past its end), every other field by name; keys that are no field (``workers``) are
        ignored."""
        fields = {f.name for f in dataclasses.fields(self.settings)}
        changes = {k: v for k, v in parameters.items() if k in fields}
        if "runs" in parameters:
            changes["seeds"] = self.seeds[:int(parameters["runs"])]
        for name, value in list(changes.items()):
            default = getattr(self.settings, name)
            if isinstance(default, tuple) and isinstance(value, int) and name != "seeds":
                changes[name] = default[:value] if value <= len(default) else tuple(range(value))
        return dataclasses.replace(self.settings, **changes)

    def scale_values(self, scale: str) -> dict[str, Any]:
        """The notebook parameters declared for `scale` (``quick`` or ``tiny``; a ``tiny`` run
        takes the quick values under its own)."""
        if scale not in SCALES[1:]:
            raise ValueError(f"unknown scale {scale!r}: choose 'quick' or 'tiny'")
        return {p.name: getattr(p, scale) for p in self.parameters
                if getattr(p, scale) is not None}

    def seeds_text(self, settings: Any) -> str:
        """Its seeds as tables name them (``200-249``; a list where they do not run on)."""
        seeds = list(settings.seeds)
        if seeds == list(range(seeds[0], seeds[-1] + 1)):
            return f"{seeds[0]}-{seeds[-1]}"
        return ", ".join(map(str, seeds))


@dataclass(frozen=True)
class Measured:
    """A study's runs, trained and measured.

    Example:

        >>> import tempfile
        >>> from replication.studies import study_spec
        >>> from replication.studies.run import run
        >>> study = study_spec("cartpole")
        >>> tiny = study.scaled({"runs": 10, "episodes": 20, "k": 10, "states_per_batch": 100, "per_batch_fit_states": 50, "map_states": 200, "map_seeds": 2, "eval_every": 10, "selection_episodes": 2, "fresh_episodes": 2, "early_episodes": 10, "lattice_states": 200})
        >>> measured = run(study, tiny, tempfile.mkdtemp(), workers=1, progress=False, seeds=[100, 101])
        >>> sorted(measured.runs), sorted(measured.extra)  # a sample: the pooled balanced maps skipped
        (['baseline', 'coverage', 'uniform'], ['lattice'])
    """

    study: Study
    settings: Any
    seeds: list[int]
    """The seeds measured (all of the settings', or a sample)."""
    configs: dict[str, Any]
    """method -> its `TrainConfig`."""
    runs: dict[str, RunTables]
    """method -> its tables, with the study's APC pass as ``coverage``."""
    extra: dict[str, Any]
    """`Measure` name -> its result."""


@dataclass(frozen=True)
class Evidence:
    """A study's committed evidence, read back: everything its rows are computed from.

    Example:

        >>> from replication.experiment.paths import FIGURES
        >>> from replication.studies import study_spec
        >>> from replication.studies.evidence import read
        >>> evidence = read(FIGURES, study_spec("cartpole"))  # the committed per-seed values, read back
        >>> len(evidence.per_seed["coverage"]), evidence.study.is_fixed(evidence.settings)
        (50, True)
    """

    study: Study
    settings: Any
    per_seed: dict[str, pd.DataFrame]
    """method -> one row per seed (index ``seed``), a column per endpoint with a value."""
    frames: dict[str, Any]
    """`EvidenceFile` name -> what its ``read`` gives."""
    provenance: dict[str, Any]
    """The per-seed file's sidecar: the notebook's parameters, the commit, the machine."""

    def values(self, endpoint: Endpoint, pair: tuple[str, str]) -> tuple[np.ndarray, np.ndarray]:
        """The compared values of `endpoint` for `pair`: per seed, or (maps, seeds)."""
        seeds = list(self.settings.seeds)
        if endpoint.paired is not None:
            return endpoint.paired(self, pair, seeds)
        return tuple(self.per_seed[m].loc[seeds, endpoint.key].to_numpy(np.float64)
                     for m in pair)
