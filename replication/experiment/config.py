"""Experiment configuration: what to train (`TrainConfig`) and how to measure it (`CoverageConfig`).

The two are hashed separately: results of training live under the training config's hash, and
APC under the coverage config's hash inside it, so a different cell size or embedding mode reuses
the trained runs. Seeds are not part of either config: they are rows of the results.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field, replace
from typing import Any

from replication.dqn import DQNConfig
from replication.envs.registry import NO_EPISODE_LIMIT, env_spec
from replication.methods import METHODS
from replication.methods import method as start_method
from replication.methods import registered as registered_methods
from replication.experiment.provenance import config_hash

__all__ = ["METHODS", "REFERENCES", "NO_EPISODE_LIMIT", "TrainConfig", "CoverageConfig", "apply_overrides", "as_dict",
           "identity", "OMIT_AT_DEFAULT",
           "lockstep_key", "without_starts", "START_FIELDS",
           "parse_seeds", "seeds_text"]

REFERENCES = ("box", "default", "pooled")
"""What a reference map can be fitted on (`CoverageConfig.reference`)."""


@dataclass(frozen=True)
class TrainConfig:
    """One method on one environment: everything that decides the trained runs."""

    env: str = "cartpole"
    """A registered env (`replication.envs.registry`: ``cartpole``, ``highway``,
    ``mountaincar``, ``acrobot`` and any registered since)."""
    method: str = "baseline"
    """A registered start method (`replication.methods.registered`: `METHODS` and any added)."""
    episodes: int = 1000
    """Episodes per seed (the paper: 1000); with `env_steps`, the most a seed trains."""
    env_steps: int | None = None
    """A budget of env steps per seed (None: episodes only). A seed stops at `episodes` episodes
    or `env_steps` steps, whichever comes first; the episode cut by the step budget is not
    recorded. For an equal-steps comparison set `episodes` high enough never to bind (methods
    whose episodes are short get fewer updates per episode under an episode budget)."""
    eval_every: int = 50
    """Training episodes between greedy evaluations (`replication.envs.greedy`; also one at the end);
    0: none (highway's default: there it would cost about a fifth of training)."""
    eval_every_steps: int = field(default=0, metadata={"identity": "omit at default"})
    """Env steps between greedy evaluations instead (0: by episodes, `eval_every`); the cadence of
    step-budget runs, where methods make different numbers of episodes in the same steps. Only
    one of `eval_every` and `eval_every_steps` may be set."""
    eval_episodes: int = 10
    """Greedy episodes per evaluation, from the env's default start distribution."""
    k: int = 100
    """Episodes per stored batch of visited states (the paper's k)."""
    k_steps: int = field(default=0, metadata={"identity": "omit at default"})
    """Env steps per stored batch instead of `k` episodes (0: by episodes); for step-budget
    runs, so that every method stores as many states per env step however short its episodes
    (`replication.experiment.lockstep.StateRecorder`). Must exceed the env's longest episode."""
    states_per_batch: int = 2000
    """Visited states stored per batch of k episodes and seed, by a seeded subsample."""
    record_steps: bool = field(default=False, metadata={"identity": "omit at default"})
    """Store each state's step in its episode (a ``step`` column; 0: the start state), so that
    an APC pass can measure the states the agent reached after its start
    (`CoverageConfig.min_step`; the second study, `replication.studies.agent_coverage`)."""
    record_episodes: bool = field(default=False, metadata={"identity": "omit at default"})
    """Store each state's own episode too (a ``state_episode`` column; needs `record_steps`), so
    that a state can be joined with its episode's start (the fourth study's T curve)."""
    keep_best: int = field(default=0, metadata={"identity": "omit at default"})
    """With n > 0, also store the weights of each seed's best greedy snapshot: the first with the
    highest mean return over its first n evaluation episodes (``best_p*`` beside the final
    ``p*`` in ``networks.pt``; at most `eval_episodes`, so that the rest can score it). A seed
    whose run ends before its first evaluation keeps its final weights there."""
    starts: Any = None
    """The start method's own parameters: an instance of the dataclass registered with `method`
    (`replication.methods`; `CoverageParams` for ``coverage``); None: the method's defaults.
    Override one field with ``starts.FIELD=VALUE`` (``--set starts.rrt_step=0.2``)."""
    env_id: str = "highway-fast-v0"
    """The env's variant, where its `EnvSpec` names some (highway: ``highway-fast-v0`` or
    ``highway-v0``); ignored, and left out of the hash, elsewhere."""
    dqn: DQNConfig = field(default_factory=DQNConfig)
    """DQN hyperparameters (`replication.dqn.DQNConfig`)."""
    learner: str = "dqn"
    """A registered learner (`replication.experiment.lockstep.register_learner`; ``dqn``: the
    stacked DQN of `replication.dqn`, built from `dqn`)."""

    def __post_init__(self) -> None:
        spec = env_spec(self.env)  # a ValueError names the registered ones
        from replication.experiment.lockstep import learner_spec

        learner_spec(self.learner)  # a ValueError names the registered ones
        params = start_method(self.method).params  # a ValueError names the registered ones
        if self.starts is None:
            object.__setattr__(self, "starts", params())
        elif type(self.starts) is not params:
            raise ValueError(f"starts={self.starts!r} is not the parameters of method "
                             f"{self.method!r}: give a {params.__name__}")
        if spec.env_ids and self.env_id not in spec.env_ids:
            raise ValueError(f"unknown env_id {self.env_id!r}: choose one of {spec.env_ids}")
        if not isinstance(self.record_steps, bool):
            raise ValueError(f"record_steps must be True or False, got {self.record_steps!r}")
        if not isinstance(self.record_episodes, bool) or (self.record_episodes
                                                          and not self.record_steps):
            raise ValueError(f"record_episodes={self.record_episodes!r} needs record_steps=True "
                             "(and must be True or False)")
        if not 0 <= self.keep_best <= self.eval_episodes or (self.keep_best and not (
                self.eval_every or self.eval_every_steps)):
            raise ValueError(f"keep_best={self.keep_best} must lie in [0, eval_episodes="
                             f"{self.eval_episodes}] and needs a greedy evaluation cadence")
        for name in ("episodes", "k", "states_per_batch", "eval_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.env_steps is not None and self.env_steps < 1:
            raise ValueError(f"env_steps must be positive or None, got {self.env_steps}")
        for name in ("eval_every", "eval_every_steps", "k_steps"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be non-negative, got {getattr(self, name)}")
        if self.eval_every and self.eval_every_steps:
            raise ValueError(f"eval_every={self.eval_every} and eval_every_steps="
                             f"{self.eval_every_steps}: set one cadence, the other 0")
        cadence = self.eval_every or self.eval_every_steps
        if cadence and self.learner != "dqn":
            raise ValueError(f"eval_every={self.eval_every}, eval_every_steps="
                             f"{self.eval_every_steps}: the greedy evaluation plays the dqn "
                             f"learner's networks, not {self.learner!r}'s; set both to 0")
        if cadence and spec.greedy is None:
            raise ValueError(f"eval_every={self.eval_every}, eval_every_steps="
                             f"{self.eval_every_steps}: {self.env!r} has no greedy evaluation "
                             "(its EnvSpec.greedy is None); set both to 0")
        longest = spec.longest_episode
        if self.k_steps and self.k_steps <= longest:
            raise ValueError(f"k_steps={self.k_steps} must exceed the longest {self.env} episode "
                             f"({longest} steps): batches are labelled by the episodes finished "
                             "in them")

    @classmethod
    def default(cls, env: str, method: str, **overrides: Any) -> "TrainConfig":
        """The defaults of `env` and `method` (its `EnvSpec.defaults`: highway-env gets its own
        DQN recipe and RRT step, MountainCar and Acrobot the zoo's recipes and budgets), under
        `overrides`."""
        return cls(env=env, method=method, **{**env_spec(env).defaults(method), **overrides})

    @property
    def hash(self) -> str:
        data = identity(self)
        if not env_spec(self.env).env_ids:
            data.pop("env_id")  # irrelevant, so not part of the identity
        return config_hash(data)


@dataclass(frozen=True)
class CoverageConfig:
    """How APC is computed from the stored batches (no retraining when it changes)."""

    cell_size: float = 2.0
    """Grid cell side, t-SNE units."""
    modes: tuple[str, ...] = ("reference", "per-batch")
    """Embedding modes to compute (see `replication.coverage`)."""
    per_batch_fit_states: int = 300
    """States of a batch embedded by a per-batch t-SNE fit; a fit's cost grows with it
    (``benchmarks/apc_result.md``), and ``01_cartpole``'s fit-size study shows what it changes."""
    reference_states: int = 5000
    """Random-policy states (starts uniform over the box) the reference map is fitted on."""
    reference_seed: int = 0
    """Seed of the reference rollouts and fit: the map belongs to the env, not to a run."""
    reference: str = "box"
    """What the reference map is fitted on. ``box``: random-policy rollouts whose starts are
    uniform over the start box that `coverage` and `uniform` draw from (so it measures "how much of
    the box-start region a method visits" and favours those methods by construction);
    ``default``: random-policy rollouts from the env's own default starts; ``pooled``: an equal
    share of the stored states of every method in `pooled_methods` (all seeds of the sweep, all
    batches): each member method weighs the same, so methods that share a start distribution
    weigh together (three box-start methods of four make it lean to the box); with the two
    compared methods only it is balanced (`replication.studies.cartpole`). A pooled map's identity
    includes its members."""
    pooled_methods: tuple[str, ...] = METHODS
    """``pooled`` only: the methods whose stored states make the map."""
    placement_iters: int = 0
    """openTSNE optimization iterations after median placement (reference mode)."""
    embedding_seeds: tuple[int, ...] = (0,)
    """Seeds whose 2-D embeddings are stored for the figures."""
    extra_cell_sizes: tuple[float, ...] = ()
    """Reference mode: APC also at these cell sizes, from the same placements (sensitivity)."""
    per_batch_cell_sizes: tuple[float, ...] = field(default=(),
                                                    metadata={"identity": "omit at default"})
    """Per-batch mode: APC also at these cell sizes, from the same fits (each batch's embedding
    voted into one grid per size): the cell-size sensitivity without refitting."""
    min_step: int = field(default=0, metadata={"identity": "omit at default"})
    """Measure only the stored states at this step of their episode or later (0: every state):
    coverage by the agent after its start, not by where the episodes started. Needs runs
    trained with `TrainConfig.record_steps`; a batch with no such state adds nothing."""

    def __post_init__(self) -> None:
        from replication.coverage import MODES

        unknown = set(self.modes) - set(MODES)
        if unknown or not self.modes:
            raise ValueError(f"modes must be a non-empty subset of {MODES}, got {self.modes}")
        if not self.cell_size > 0:
            raise ValueError(f"cell_size must be positive, got {self.cell_size}")
        for name in ("per_batch_fit_states", "reference_states"):
            if getattr(self, name) < 10:
                raise ValueError(f"{name} must be at least 10, got {getattr(self, name)}")
        for name in ("extra_cell_sizes", "per_batch_cell_sizes"):
            if any(not c > 0 for c in getattr(self, name)):
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.reference not in REFERENCES:
            raise ValueError(f"reference must be one of {REFERENCES}, got {self.reference!r}")
        known = registered_methods()
        unknown = set(self.pooled_methods) - set(known)
        if self.reference == "pooled" and (unknown or not self.pooled_methods):
            raise ValueError(f"pooled_methods must be a non-empty subset of {known}, got "
                             f"{self.pooled_methods}")
        if self.placement_iters < 0 or self.reference_seed < 0:
            raise ValueError("placement_iters and reference_seed must be non-negative")
        if isinstance(self.min_step, bool) or not isinstance(self.min_step, int) or self.min_step < 0:
            raise ValueError(f"min_step must be a non-negative int, got {self.min_step!r}")

    @property
    def hash(self) -> str:
        return config_hash(identity(self))

    def per_reference(self, references: typing.Sequence[str]) -> dict[str, "CoverageConfig"]:
        """reference map name -> the config that measures under it: this one for ``box`` (the
        figures' map: every mode, embeddings and extra cell sizes), reference mode alone under
        every other map (``default``, ``pooled``)."""
        unknown = set(references) - set(REFERENCES)
        if unknown:
            raise ValueError(f"unknown reference map(s) {sorted(unknown)}: choose among {REFERENCES}")
        return {name: self if name == "box" else replace(
                    self, reference=name, modes=("reference",), extra_cell_sizes=(),
                    embedding_seeds=()) for name in references}

    def reference_key(self, train: TrainConfig) -> dict:
        """What identifies the env's reference map (a pooled map adds its members)."""
        key = {"env": train.env, "states": self.reference_states, "seed": self.reference_seed,
               "reference": self.reference}
        if env_spec(train.env).env_ids:
            key["env_id"] = train.env_id
        return key


START_FIELDS = ("method", "starts")
"""The fields of `TrainConfig` that decide only how starts are chosen."""


def without_starts(data: dict) -> dict:
    """A `TrainConfig` as a dict (`as_dict`) without `START_FIELDS`."""
    return {name: value for name, value in data.items() if name not in START_FIELDS}


def lockstep_key(config: TrainConfig) -> str:
    """Configs with equal keys differ only in how starts are chosen, so their seeds can train
    side by side in one lockstep run."""
    return config_hash(without_starts(as_dict(config)))


OMIT_AT_DEFAULT = {"identity": "omit at default"}
"""A field's metadata for "left out of the config's identity while at its default": a field
added after results were stored keeps their hashes (a field without it is always hashed)."""


def identity(config: Any) -> dict:
    """`as_dict` of a (nested) config without the fields at their default whose metadata is
    `OMIT_AT_DEFAULT`: what a config hash is computed from."""
    def convert(value: Any) -> Any:
        if dataclasses.is_dataclass(value):
            return {f.name: convert(getattr(value, f.name)) for f in dataclasses.fields(value)
                    if not (f.metadata.get("identity") == OMIT_AT_DEFAULT["identity"]
                            and getattr(value, f.name) == f.default)}
        if isinstance(value, tuple):
            return [convert(v) for v in value]
        return value
    return convert(config)


def as_dict(config: Any) -> dict:
    """A (nested) config dataclass as a JSON-ready dict (tuples as lists)."""
    def convert(value: Any) -> Any:
        if dataclasses.is_dataclass(value):
            return {f.name: convert(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, tuple):
            return [convert(v) for v in value]
        return value
    return convert(config)


def _convert(text: str, annotation: Any, where: str) -> Any:
    """`text` as a value of the field's type, or a ValueError."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType) and type(None) in args:
        if text.lower() == "none":
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _convert(text, inner, where)
    try:
        if annotation is bool:
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            return text.lower() in ("true", "1")
        if annotation in (int, float, str):
            return annotation(text)
        if origin is tuple:
            (inner, *_) = typing.get_args(annotation)
            parts = [p for p in text.replace(" ", "").split(",") if p]
            return tuple(inner(p) for p in parts)
    except ValueError:
        pass
    else:
        raise ValueError(f"cannot set {where}: unsupported type {annotation}")
    name = getattr(annotation, "__name__", str(annotation))
    article = "an" if name[:1].lower() in "aeiou" else "a"
    raise ValueError(f"bad value for {where}: {text!r} is not {article} {name}")


def apply_overrides(config: Any, overrides: list[str], _prefix: str = "") -> Any:
    """Apply ``FIELD=VALUE`` strings (``dqn.learning_rate=5e-4`` for nested fields) to a config
    dataclass; unknown fields and bad values raise a ValueError naming them."""
    changes: dict[str, Any] = {}
    nested: dict[str, list[str]] = {}
    hints = typing.get_type_hints(type(config))
    names = {f.name for f in dataclasses.fields(config)}
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"override {item!r} must look like FIELD=VALUE")
        key, value = item.split("=", 1)
        head, _, rest = key.partition(".")
        if head not in names:
            raise ValueError(f"unknown field {_prefix + key!r}; known: {sorted(names)}")
        if rest:
            if not dataclasses.is_dataclass(getattr(config, head)):
                raise ValueError(f"field {head!r} has no sub-fields (got {key!r})")
            nested.setdefault(head, []).append(f"{rest}={value}")
        else:
            if dataclasses.is_dataclass(getattr(config, head)):
                raise ValueError(f"set the fields of {head!r} one by one, e.g. {head}.FIELD=VALUE")
            changes[head] = _convert(value, hints[head], _prefix + key)
    for head, items in nested.items():
        changes[head] = apply_overrides(getattr(config, head), items, f"{_prefix}{head}.")
    try:
        return dataclasses.replace(config, **changes)
    except TypeError as err:  # e.g. a comparison of a wrongly typed value in validation
        raise ValueError(f"bad override {overrides}: {err}") from None


def seeds_text(seeds: list[int]) -> str:
    """`parse_seeds`'s inverse: sorted distinct seeds as ``"0-49"`` or ``"0,2,5-7"``."""
    spans: list[list[int]] = []
    for seed in sorted(set(seeds)):
        if spans and seed == spans[-1][1] + 1:
            spans[-1][1] = seed
        else:
            spans.append([seed, seed])
    return ",".join(f"{lo}" if lo == hi else f"{lo}-{hi}" for lo, hi in spans)


def parse_seeds(text: str) -> list[int]:
    """``"0-49"``, ``"3"`` or ``"0,2,5-7"`` as a sorted list of distinct seeds."""
    seeds: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                lo, hi = (int(v) for v in part.split("-", 1))
                if lo > hi:
                    raise ValueError
                seeds.update(range(lo, hi + 1))
            else:
                seeds.add(int(part))
        except ValueError:
            raise ValueError(f"bad seed range {text!r}: use forms like 0-49, 3 or 0,2,5-7") from None
    if not seeds or min(seeds) < 0:
        raise ValueError(f"bad seed range {text!r}: seeds must be non-negative integers")
    return sorted(seeds)
