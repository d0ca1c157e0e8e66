"""The evidence behind the verdict table, committed beside it: every per-seed value it is computed
from, and the table rebuilt from those files alone, without training.

`write` puts three small CSV files beside ``verdict.md`` (floats in Python's shortest round-trip
form, which pandas reads back as the value written, bit for bit), each with a JSON sidecar (the
notebook's parameters, the commit, the machine):

- ``verdict_per_seed.csv``: one row per (method, seed), a column per per-seed endpoint
  (`replication.protocol.ENDPOINTS` but the balanced maps), ``solved`` (whether any checkpoint
  reached `Protocol.solved`; where not, ``episodes_to_solve`` holds the censoring value) and
  ``steps_to_solve`` (the env steps at that checkpoint, or at the last one);
- ``verdict_balanced.csv``: one row per (comparison, method, map seed, seed): the final
  reference-mode APC under that comparison's balanced map;
- ``verdict_censoring.csv``: per method, how many runs reached the solved level and how many are
  censored.

`rebuild` reads them back and writes the table as the notebook did; `tests/test_evidence.py`
checks that it equals the committed ``verdict.md`` byte for byte.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from replication.analysis import render, verdict, verdict2, verdict3
from replication.protocol import COMPARISONS, ENDPOINTS, Protocol

__all__ = ["PER_SEED", "BALANCED", "CENSORING", "NOTE", "Evidence", "write", "read", "rebuild",
           "per_seed_columns", "evidence_columns", "PER_SEED2", "SENSITIVITY2", "LATTICE2",
           "NOTE2", "write2", "rebuild2", "PER_SEED3", "BALANCED3", "NOTE3", "write3",
           "rebuild3"]

PER_SEED, BALANCED, CENSORING = "verdict_per_seed", "verdict_balanced", "verdict_censoring"
"""The evidence files' names (``.csv``, with a ``.json`` sidecar each) in the figures folder."""
NOTE = ("Measured by `notebooks/05_verdict.ipynb`; the paper's column is its reported number, not "
        "ours. Everything else this project reports is exploratory.")
"""The sentence under the verdict table."""


def per_seed_columns() -> list[str]:
    """The per-seed endpoints of the table (every `ENDPOINTS` key but the balanced maps')."""
    return [e.key for e in ENDPOINTS if e.key != "apc_balanced"]


def evidence_columns() -> list[str]:
    """Every per-seed column the evidence file holds: the endpoints, then when 475 was reached."""
    return [*per_seed_columns(), "solved", "steps_to_solve"]


@dataclass(frozen=True)
class Evidence:
    """The verdict's inputs as `replication.analysis.verdict.verdict_rows` takes them."""

    per_seed: dict[str, pd.DataFrame]
    """method -> one row per seed (index ``seed``), a column per per-seed endpoint and
    ``solved``."""
    balanced: dict[tuple[str, str], dict[str, pd.DataFrame]]
    """(treatment, control) -> method -> APC, a row per map seed, a column per seed."""
    provenance: dict[str, Any]
    """The notebook's parameters and what else its sidecar holds."""

    @property
    def protocol(self) -> Protocol:
        """The protocol the notebook ran, from its parameters."""
        from replication.experiment.confirmatory import notebook_protocol

        return notebook_protocol(self.provenance["parameters"])


def _write_csv(figures_dir: Path, name: str, frame: pd.DataFrame, sidecar: dict) -> list[Path]:
    from replication.experiment.provenance import atomic_write, git_commit, git_dirty, write_json
    from replication.experiment.codepaths import machine

    csv = atomic_write(figures_dir / f"{name}.csv",
                       lambda tmp: frame.to_csv(tmp, index=False, lineterminator="\n"))
    meta = {"table": name, **sidecar, "git_commit": git_commit().removesuffix("-dirty"),
            "git_dirty": git_dirty(), "machine": machine()}
    return [csv, write_json(figures_dir / f"{name}.json", meta)]


def write(figures_dir: str | Path, per_seed: dict[str, pd.DataFrame],
          balanced: dict[tuple[str, str], dict[str, pd.DataFrame]],
          provenance: dict[str, Any]) -> list[Path]:
    """Write the three evidence files and their sidecars into `figures_dir`."""
    figures_dir = Path(figures_dir)
    seeds = pd.concat({m: f[evidence_columns()] for m, f in per_seed.items()},
                      names=["method"]).reset_index()
    maps = pd.concat({(t, c, m): frame.stack().rename("apc")
                      for (t, c), methods in balanced.items() for m, frame in methods.items()},
                     names=["treatment", "control", "method", "map", "seed"]).reset_index()
    solved = seeds.groupby("method", sort=False)["solved"]
    censoring = pd.DataFrame({"runs": solved.size(), "reached": solved.sum(),
                              "censored": solved.size() - solved.sum()}).reset_index()
    return [path for name, frame in ((PER_SEED, seeds), (BALANCED, maps), (CENSORING, censoring))
            for path in _write_csv(figures_dir, name, frame, provenance)]


def read(figures_dir: str | Path) -> Evidence:
    """The evidence files of `figures_dir` as `write` wrote them."""
    figures_dir = Path(figures_dir)
    missing = [f"{n}.csv" for n in (PER_SEED, BALANCED) if not (figures_dir / f"{n}.csv").exists()]
    if missing:
        raise FileNotFoundError(f"{figures_dir} holds no {', '.join(missing)}: run "
                                "notebooks/05_verdict.ipynb to write the verdict's evidence")
    seeds = pd.read_csv(figures_dir / f"{PER_SEED}.csv")
    per_seed = {m: f.drop(columns="method").set_index("seed")
                for m, f in seeds.groupby("method", sort=False)}
    maps = pd.read_csv(figures_dir / f"{BALANCED}.csv")
    balanced = {}
    for pair in COMPARISONS:
        rows = maps[(maps["treatment"] == pair[0]) & (maps["control"] == pair[1])]
        balanced[pair] = {m: rows[rows["method"] == m].pivot(index="map", columns="seed",
                                                              values="apc") for m in pair}
    provenance = json.loads((figures_dir / f"{PER_SEED}.json").read_text())
    return Evidence(per_seed, balanced, provenance)


def rebuild(figures_dir: str | Path) -> tuple[str, str]:
    """The verdict table and its summary, computed from the evidence files of `figures_dir`."""
    evidence = read(figures_dir)
    rows = verdict.verdict_rows(evidence.per_seed, evidence.balanced, evidence.protocol)
    return (render.verdict_markdown(rows, NOTE, verdict.censoring(evidence.per_seed)),
            render.verdict_summary(rows))


# ----------------------------------------------------------------------------- the second protocol

PER_SEED2, SENSITIVITY2, LATTICE2 = "protocol2_per_seed", "protocol2_sensitivity", "protocol2_lattice"
"""The second protocol's evidence files (``.csv`` with a ``.json`` sidecar each)."""
NOTE2 = ("Measured by `notebooks/06_agent_coverage.ipynb` under `replication.protocol2`, fixed "
         "before these runs; the paper's column is its reported number, not ours.")
"""The sentence under the second protocol's table."""


def write2(figures_dir: str | Path, study: Any, per_seed: dict[str, pd.DataFrame],
           provenance: dict[str, Any]) -> list[Path]:
    """Write the second protocol's evidence: per-seed endpoints, the agent lattice at every
    cell factor, and the sensitivity grid's per-seed APC."""
    figures_dir = Path(figures_dir)
    seeds = pd.concat(per_seed, names=["method"]).reset_index()
    lattice = pd.concat({m: f.stack().rename("cells") for m, f in study.lattice.items()},
                        names=["method", "seed", "factor"]).reset_index()
    frames = ((PER_SEED2, seeds), (LATTICE2, lattice), (SENSITIVITY2, study.sensitivity))
    return [path for name, frame in frames
            for path in _write_csv(figures_dir, name, frame, provenance)]


def _per_seed(figures_dir: str | Path, name: str,
              notebook: str) -> tuple[dict[str, pd.DataFrame], dict[str, Any]]:
    """method -> its per-seed endpoints, from the evidence file `name` of `figures_dir`, and that
    file's sidecar (the notebook's parameters); a FileNotFoundError naming `notebook` if absent."""
    figures_dir = Path(figures_dir)
    if not (figures_dir / f"{name}.csv").exists():
        raise FileNotFoundError(f"{figures_dir} holds no {name}.csv: run "
                                f"notebooks/{notebook}.ipynb")
    seeds = pd.read_csv(figures_dir / f"{name}.csv")
    per_seed = {m: f.drop(columns="method").set_index("seed")
                for m, f in seeds.groupby("method", sort=False)}
    return per_seed, json.loads((figures_dir / f"{name}.json").read_text())


def rebuild2(figures_dir: str | Path) -> tuple[str, str]:
    """The second protocol's table and its plain sentences, computed from its evidence files
    alone."""
    from replication.experiment.confirmatory2 import notebook_protocol2

    per_seed, provenance = _per_seed(figures_dir, PER_SEED2, "06_agent_coverage")
    protocol = notebook_protocol2(provenance["parameters"])
    rows = verdict2.rows(per_seed, protocol)
    equivalence = verdict2.equivalence_rows(per_seed, protocol)
    return render.protocol2_markdown(rows, equivalence, NOTE2), render.protocol2_plain(rows, equivalence)


# ----------------------------------------------------------------------------- the highway protocol

PER_SEED3, BALANCED3 = "protocol3_per_seed", "protocol3_balanced"
"""The highway protocol's evidence files (``.csv`` with a ``.json`` sidecar each)."""
NOTE3 = ("Measured by `notebooks/07_highway_verdict.ipynb` under `replication.protocol3`, fixed "
         "before these runs.")
"""The sentence under the highway protocol's table."""


def write3(figures_dir: str | Path, study: Any, per_seed: dict[str, pd.DataFrame],
           provenance: dict[str, Any]) -> list[Path]:
    """Write the highway protocol's evidence: per-seed endpoints and every balanced map's
    per-seed APC."""
    figures_dir = Path(figures_dir)
    seeds = pd.concat(per_seed, names=["method"]).reset_index()
    maps = pd.concat({m: f.stack().rename("apc") for m, f in study.balanced.items()},
                     names=["method", "map", "seed"]).reset_index()
    return [path for name, frame in ((PER_SEED3, seeds), (BALANCED3, maps))
            for path in _write_csv(figures_dir, name, frame, provenance)]


def rebuild3(figures_dir: str | Path) -> tuple[str, str]:
    """The highway protocol's table and its plain sentences, computed from its evidence files
    alone."""
    from replication.experiment.confirmatory3 import notebook_protocol3

    per_seed, provenance = _per_seed(figures_dir, PER_SEED3, "07_highway_verdict")
    protocol = notebook_protocol3(provenance["parameters"])
    rows = verdict3.rows(per_seed, protocol)
    return render.protocol3_markdown(rows, NOTE3), render.protocol3_plain(rows)
