"""The results store: parquet and JSON under ``data/``, keyed by config hashes, written atomically.

Layout of one run (an env, a method and a training-config hash)::

    <root>/<env>/<method>/<train hash>/
        config.json                      resolved TrainConfig, versions, git commit
        chunks/seeds-0000-0024.episodes.parquet   one file per trained chunk of seeds
        chunks/seeds-0000-0024.states.parquet
        chunks/seeds-0000-0024.networks.pt        final weights (a state_dict of tensors)
        episodes.parquet  states.parquet          all chunks merged, sorted by seed
        coverage/<coverage hash>/
            config.json
            chunks/seeds-0000-0024.coverage.parquet  (+ .embeddings.parquet)
            coverage.parquet  embeddings.parquet
    <root>/<env>/reference/<hash>/map.parquet, map.json   the env's reference t-SNE map

Nothing is ever unpickled: tables are parquet, metadata JSON, and networks a dict of tensors
loaded with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from replication.provenance import atomic_write, write_json

__all__ = ["RunStore", "write_parquet", "read_parquet", "chunk_name"]


def write_parquet(path: Path, frame: pd.DataFrame) -> Path:
    """Write `frame` atomically (same data -> byte-identical file)."""
    return atomic_write(path, lambda tmp: frame.to_parquet(tmp, index=False, engine="pyarrow"))


def read_parquet(path: Path) -> pd.DataFrame:
    return pd.read_parquet(path, engine="pyarrow")


def chunk_name(seeds: list[int]) -> str:
    return f"seeds-{min(seeds):04d}-{max(seeds):04d}-n{len(seeds)}"


class RunStore:
    """Paths and validated reads/writes of one run directory."""

    def __init__(self, root: str | Path, env: str, method: str, train_hash: str) -> None:
        self.dir = Path(root) / env / method / train_hash
        self.chunks = self.dir / "chunks"

    @classmethod
    def of(cls, root: str | Path, config: Any) -> "RunStore":
        """The store of a `TrainConfig`."""
        return cls(root, config.env, config.method, config.hash)

    # ------------------------------------------------------------------ training chunks

    def chunk_files(self, name: str) -> dict[str, Path]:
        return {kind: self.chunks / f"{name}.{kind}" for kind in
                ("episodes.parquet", "states.parquet", "networks.pt")}

    def finished_seeds(self, episodes: int) -> set[int]:
        """Seeds whose chunk files exist and hold `episodes` episodes each."""
        done: set[int] = set()
        for path in sorted(self.chunks.glob("*.episodes.parquet")) if self.chunks.exists() else []:
            name = path.name[: -len(".episodes.parquet")]
            files = self.chunk_files(name)
            if not all(p.exists() for p in files.values()):
                continue
            try:
                frame = read_parquet(path)
            except Exception:  # an unreadable file is unfinished work, redone
                continue
            counts = frame.groupby("seed")["episode"].max()
            if len(counts) and (counts == episodes).all() and (
                frame.groupby("seed").size() == episodes
            ).all():
                done.update(int(s) for s in counts.index)
        return done

    def write_chunk(self, seeds: list[int], episodes: pd.DataFrame, states: pd.DataFrame,
                    networks: dict[str, Any]) -> None:
        import torch

        files = self.chunk_files(chunk_name(seeds))
        atomic_write(files["networks.pt"], lambda tmp: torch.save(networks, tmp))
        write_parquet(files["states.parquet"], states)
        write_parquet(files["episodes.parquet"], episodes)  # last: marks the chunk complete

    def merge(self) -> None:
        """Merge every finished chunk into ``episodes.parquet`` and ``states.parquet``."""
        for kind in ("episodes", "states"):
            parts = [read_parquet(p) for p in sorted(self.chunks.glob(f"*.{kind}.parquet"))]
            frame = pd.concat(parts, ignore_index=True)
            frame = frame.sort_values(["seed", "episode"], kind="stable").reset_index(drop=True)
            write_parquet(self.dir / f"{kind}.parquet", frame)

    def networks(self) -> dict[int, dict[str, Any]]:
        """seed -> its final state_dict (tensors), from every chunk."""
        import torch

        out: dict[int, dict[str, Any]] = {}
        for path in sorted(self.chunks.glob("*.networks.pt")):
            stacked = torch.load(path, weights_only=True)
            seeds = stacked.pop("seeds").tolist()
            for row, seed in enumerate(seeds):
                out[int(seed)] = {name: t[row:row + 1] for name, t in stacked.items()}
        return out

    def write_config(self, config: dict) -> None:
        write_json(self.dir / "config.json", config)

    # ------------------------------------------------------------------ coverage

    def coverage_dir(self, coverage_hash: str) -> Path:
        return self.dir / "coverage" / coverage_hash

    def finished_coverage(self, coverage_hash: str) -> set[int]:
        chunks = self.coverage_dir(coverage_hash) / "chunks"
        done: set[int] = set()
        for path in sorted(chunks.glob("*.coverage.parquet")) if chunks.exists() else []:
            try:
                done.update(int(s) for s in read_parquet(path)["seed"].unique())
            except Exception:
                continue
        return done

    def merge_coverage(self, coverage_hash: str) -> None:
        folder = self.coverage_dir(coverage_hash)
        for kind, keys in (("coverage", ["seed", "mode", "cell_size", "episode"]),
                           ("embeddings", ["seed", "mode", "episode"])):
            parts = [read_parquet(p) for p in sorted((folder / "chunks").glob(f"*.{kind}.parquet"))]
            parts = [p for p in parts if len(p)]
            if not parts:
                continue
            frame = pd.concat(parts, ignore_index=True).sort_values(keys, kind="stable")
            write_parquet(folder / f"{kind}.parquet", frame.reset_index(drop=True))


def reference_paths(root: str | Path, env: str, key_hash: str) -> tuple[Path, Path]:
    folder = Path(root) / env / "reference" / key_hash
    return folder / "map.parquet", folder / "map.json"


def save_reference(root: str | Path, env: str, key_hash: str, arrays: dict, meta: dict) -> None:
    table, info = reference_paths(root, env, key_hash)
    states, embedding = arrays["states"], arrays["embedding"]
    frame = pd.DataFrame(states, columns=[f"s{j}" for j in range(states.shape[1])])
    frame["x"], frame["y"] = embedding[:, 0], embedding[:, 1]
    write_parquet(table, frame)
    write_json(info, {**meta, "mean": arrays["mean"], "scale": arrays["scale"],
                      "perplexity": arrays["perplexity"]})


def load_reference(root: str | Path, env: str, key_hash: str) -> dict | None:
    table, info = reference_paths(root, env, key_hash)
    if not (table.exists() and info.exists()):
        return None
    frame = read_parquet(table)
    meta = json.loads(info.read_text())
    states = frame[[c for c in frame.columns if c.startswith("s")]].to_numpy(np.float64)
    return {"states": states, "embedding": frame[["x", "y"]].to_numpy(np.float64),
            "mean": np.asarray(meta["mean"]), "scale": np.asarray(meta["scale"]),
            "perplexity": float(meta["perplexity"])}
