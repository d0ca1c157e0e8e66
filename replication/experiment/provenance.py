"""Provenance and atomic output: config hashes, git commit, package versions, safe writes.

Every result under ``data/`` and every figure under ``figures/`` is written through these
helpers, so an interrupted run never leaves a half-written file and every artifact can be traced
to the code and configuration that made it.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any, Callable

__all__ = [
    "PACKAGES",
    "CODE",
    "config_hash",
    "code_fingerprint",
    "git_commit",
    "git_dirty",
    "run_header",
    "package_versions",
    "atomic_write",
    "write_json",
    "save_figure",
]

PACKAGES = (
    "numpy", "scipy", "pandas", "pyarrow", "torch", "gymnasium", "highway-env",
    "stable-baselines3", "openTSNE", "matplotlib", "papermill",
)
REPO = Path(__file__).resolve().parents[2]

CODE = {
    "training": ("dqn", "envs.adapters", "envs.greedy", "envs.highway", "envs.tasks",
                  "experiment.codepaths", "experiment.config", "experiment.engine",
                  "experiment.lockstep", "experiment.provenance", "experiment.store",
                  "experiment.training",
                  "fast.gymnasium", "fast.highway", "fast.kernels", "fast.reductions",
                  "fast.torch", "fast.traffic", "matmul", "methods", "methods.dessca", "seeding",
                  "starts", "validation"),
    "coverage": ("coverage", "envs.adapters", "envs.highway", "envs.rollouts", "envs.wrappers",
                  "experiment.codepaths", "experiment.config", "experiment.measure",
                  "experiment.provenance", "experiment.store", "fast.highway", "fast.neighbors",
                  "fast.traffic", "fast.tsne_descent", "seeding", "starts", "validation"),
    "evaluation": ("coverage", "dqn", "envs.adapters", "envs.greedy", "experiment.codepaths",
                  "experiment.evaluation", "experiment.store", "fast.gymnasium", "fast.kernels",
                  "fast.neighbors", "fast.proven", "fast.reductions", "fast.torch",
                  "fast.tsne_descent", "matmul", "seeding"),
}
"""The modules of `replication` (dotted, below the package) whose source decides each kind of
stored result. A result is reused only while the fingerprint of its kind's modules is unchanged."""


def _jsonable(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot serialize {type(value).__name__} {value!r} to JSON")


def config_hash(config: Any, length: int = 12) -> str:
    """A short stable hash of a JSON-serializable config (keys sorted)."""
    text = json.dumps(config, sort_keys=True, default=_jsonable, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:length]


def code_fingerprint(kind: str) -> str:
    """A short SHA-256 of the source of the modules that produce results of `kind` (a key of
    `CODE`): any edit to them, a comment included, gives another fingerprint."""
    if kind not in CODE:
        raise ValueError(f"unknown result kind {kind!r}: choose one of {sorted(CODE)}")
    digest = hashlib.sha256()
    package = Path(__file__).resolve().parent.parent
    for name in sorted(CODE[kind]):
        path = package.joinpath(*name.split("."))
        source = path.with_suffix(".py") if path.with_suffix(".py").exists() else path / "__init__.py"
        digest.update(name.encode() + b"\0" + source.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


OUTPUTS = ("figures", "README.md", "data")
"""What `make reproduce` itself rewrites: changes there do not make the code dirty."""


def git_dirty() -> bool | None:
    """Whether tracked files other than the pipeline's own outputs (`OUTPUTS`) differ from HEAD
    (None outside a git checkout)."""
    excludes = [f":(exclude){path}" for path in OUTPUTS]
    try:
        out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".",
                              *excludes], cwd=REPO, capture_output=True, text=True,
                             check=True).stdout
        return bool(out.strip())
    except (OSError, subprocess.CalledProcessError):
        return None


def git_commit() -> str:
    """The repository's HEAD commit, with ``-dirty`` when source files changed (`git_dirty`);
    ``unknown`` outside a git checkout."""
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("-dirty" if git_dirty() else "")


def run_header(command: str) -> str:
    """A benchmark result's first line: the command, the commit (`git_commit`), the date, the
    cores and the load average at the start, so a number on a busy machine shows as such."""
    import datetime
    import os

    commit = git_commit()
    short = commit[:12] + ("-dirty" if commit.endswith("-dirty") else "")
    return (f"Command: `{command}` at `{short}`, {datetime.date.today().isoformat()}, "
            f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at the start.\n")


def package_versions(names: tuple[str, ...] = PACKAGES) -> dict[str, str]:
    out = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def atomic_write(path: str | os.PathLike, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp_path)`` on a temporary file beside `path`, then move it into place with
    ``os.replace`` (atomic on POSIX): readers see the old file or the new one, never a part."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write `obj` as indented JSON, atomically."""
    def write(tmp: str) -> None:
        with open(tmp, "w") as f:
            json.dump(obj, f, indent=2, sort_keys=True, default=_jsonable)
            f.write("\n")
    return atomic_write(path, write)


def save_figure(fig: Any, name: str, figures_dir: str | os.PathLike, sidecar: dict) -> list[Path]:
    """Save a matplotlib figure as ``name.png`` and ``name.pdf`` plus ``name.json`` holding
    `sidecar` (config, seeds, config hashes...), the git commit, package versions and the
    machine (`replication.experiment.codepaths.machine`: CPU, kernels, pinned code paths, threads)."""
    from replication.experiment.codepaths import machine

    figures_dir = Path(figures_dir)
    paths = []
    # no creation dates in the files: the same figure gives the same bytes
    for ext, kwargs in (("png", {"dpi": 150}), ("pdf", {"metadata": {"CreationDate": None}})):
        target = figures_dir / f"{name}.{ext}"
        atomic_write(target, lambda tmp, e=ext, k=kwargs: fig.savefig(tmp, format=e,
                                                                     bbox_inches="tight", **k))
        paths.append(target)
    meta = {"figure": name, **sidecar, **colour_scales(fig),
            "git_commit": git_commit().removesuffix("-dirty"), "git_dirty": git_dirty(),
            "versions": package_versions(), "machine": machine()}
    paths.append(write_json(figures_dir / f"{name}.json", meta))
    return paths


def colour_scales(fig: Any) -> dict[str, Any]:
    """What a reader needs a colorbar for: the panels (titles or labels) whose images or
    collections map values to colours (``color_scales``), and how many colorbars the figure has
    (``colorbars``); a test of the site reads them from the figure's sidecar."""
    import numpy as np
    from matplotlib.cm import ScalarMappable

    def scale(m: Any) -> bool:  # two values (occupied or not) are categories: a legend's job
        values = None if not isinstance(m, ScalarMappable) else m.get_array()
        return values is not None and np.unique(np.ma.compressed(np.ma.masked_invalid(
            np.ma.asarray(values, dtype=float)))).size > 2

    bars = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    scaled = [ax.get_title() or ax.get_xlabel() or f"panel {i}"
              for i, ax in enumerate(fig.axes)
              if ax not in bars and any(scale(m) for m in (*ax.images, *ax.collections))]
    return {"color_scales": scaled, "colorbars": len(bars)}
