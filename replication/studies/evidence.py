"""A study's evidence, committed in its folder beside its table: every per-seed value its rows are
computed from, and `read`, which gives them back without training.

`write` puts ``per_seed.csv`` (one row per method and seed, a column per endpoint with a per-seed
value and `Study.extra_columns`) and every `Study.evidence` file into the study's folder, floats
in Python's shortest round-trip form (pandas reads each back as the value written, bit for bit),
each with a JSON sidecar: the notebook's parameters, the commit, the machine.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

from replication.experiment.codepaths import machine
from replication.experiment.provenance import atomic_write, git_commit, git_dirty, write_json
from replication.studies.run import per_seed_columns
from replication.studies.spec import Evidence, Measured, Study

__all__ = ["PER_SEED", "folder", "write", "read", "write_frame", "input_evidence"]

PER_SEED = "per_seed"
"""The per-seed file's stem."""


def folder(figures_dir: str | Path, study: Study) -> Path:
    """Where `study`'s table, sentences, evidence and figures live under `figures_dir`."""
    return Path(figures_dir) / "studies" / study.name


def write_frame(where: Path, name: str, frame: pd.DataFrame, sidecar: dict) -> list[Path]:
    """`frame` as ``name.csv`` in `where` (atomically), with its ``name.json`` sidecar."""
    where.mkdir(parents=True, exist_ok=True)
    csv = atomic_write(where / f"{name}.csv",
                       lambda tmp: frame.to_csv(tmp, index=False, lineterminator="\n"))
    meta = {"table": name, **sidecar, "git_commit": git_commit().removesuffix("-dirty"),
            "git_dirty": git_dirty(), "machine": machine()}
    return [csv, write_json(where / f"{name}.json", meta)]


def write(figures_dir: str | Path, measured: Measured, per_seed: dict[str, pd.DataFrame],
          provenance: dict[str, Any]) -> list[Path]:
    """Write `measured`'s per-seed file and every evidence file of its study."""
    study, where = measured.study, folder(figures_dir, measured.study)
    seeds = pd.concat({m: f[per_seed_columns(study)] for m, f in per_seed.items()},
                      names=["method"]).reset_index()
    frames = [(PER_SEED, seeds)] + [(f.name, f.frame(measured, per_seed)) for f in study.evidence]
    return [path for name, frame in frames for path in write_frame(where, name, frame, provenance)]


def read(figures_dir: str | Path, study: Study) -> Evidence:
    """`study`'s evidence as `write` wrote it under `figures_dir`, at the settings its sidecar
    records; a FileNotFoundError naming the notebook that writes it where a file is missing."""
    where = folder(figures_dir, study)
    needed = [PER_SEED] + [f.name for f in study.evidence
                           if f.read is not None and not f.added_after]
    missing = [f"{n}.csv" for n in needed if not (where / f"{n}.csv").exists()]
    if missing:
        raise FileNotFoundError(f"{where} holds no {', '.join(missing)}: run "
                                f"notebooks/{study.notebook}.ipynb to write study "
                                f"{study.name!r}'s evidence")
    provenance = json.loads((where / f"{PER_SEED}.json").read_text())
    settings = study.scaled(provenance["parameters"])
    table = pd.read_csv(where / f"{PER_SEED}.csv")
    per_seed = {m: f.drop(columns="method").set_index("seed")
                for m, f in table.groupby("method", sort=False)}
    frames = {f.name: (f.read(pd.read_csv(where / f"{f.name}.csv"), settings)
                       if (where / f"{f.name}.csv").exists() else None)
              for f in study.evidence if f.read is not None}
    return Evidence(study, settings, per_seed, frames, provenance)


def input_evidence(figures_dir: str | Path, study: Study, name: str) -> Path:
    """The per-seed file of study `name`, one of `study`'s declared inputs (`Study.inputs`),
    under the same `figures_dir` (a smoke run reads its own smoke-scale input, never the
    committed one); a FileNotFoundError naming the notebook to run first where it is missing."""
    from replication.studies.registry import study_spec

    if name not in study.inputs:
        raise ValueError(f"study {study.name!r} does not declare {name!r} among its inputs "
                         f"{study.inputs}: add it to Study.inputs")
    path = folder(figures_dir, study_spec(name)) / f"{PER_SEED}.csv"
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: study {study.name!r} reads study {name!r}'s "
                                f"evidence; run notebooks/{study_spec(name).notebook}.ipynb with "
                                f"the same figures_dir first")
    return path
