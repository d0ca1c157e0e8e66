"""The results store: parquet and JSON under ``data/runs``, keyed by config hashes, written atomically.

Layout of one run (an env, a method and a training-config hash)::

    <root>/<env>/<method>/<train hash>/
        config.json                      resolved TrainConfig, versions, git commit, code
        chunks/<chunk>.episodes.parquet  one set of files per trained chunk of seeds
        chunks/<chunk>.states.parquet
        chunks/<chunk>.networks.pt       final weights (a state_dict of tensors)
        chunks/<chunk>.greedy.parquet    the common greedy evaluation (`replication.envs.greedy`)
        chunks/<chunk>.json              the chunk's manifest, written last
        episodes.parquet  states.parquet  greedy.parquet
                                         all complete chunks merged, sorted by (seed, episode)
        coverage/<coverage hash>/
            config.json
            chunks/<chunk>.coverage.parquet, <chunk>.embeddings.parquet, <chunk>.json
            coverage.parquet  embeddings.parquet
        evaluation-<hash>.parquet        held-out evaluation (`replication.experiment.evaluation`)
    <root>/<env>/reference/<hash>/map.parquet, map.json   the env's reference t-SNE map

A chunk's name is a function of its seeds alone (`chunk_name`). Its **manifest** lists the seeds,
the fingerprint of the code that produced it (`replication.experiment.provenance.code_fingerprint`) and the
SHA-256 of each of its files; it is written after them, so a chunk without a valid manifest is
unfinished work, never merged. A chunk whose files do not match their manifest is named in a
warning and redone; one made by other code is redone too (or reused, with a warning, when the
caller passes ``reuse_stale=True``). Nothing is ever unpickled: tables are parquet, metadata
JSON, networks a dict of tensors loaded with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from replication.experiment.provenance import atomic_write, config_hash, write_json

__all__ = ["RunStore", "write_parquet", "read_parquet", "chunk_name", "episodes_frame",
           "states_frame", "ReferenceCache", "StoreWarning"]


class StoreWarning(UserWarning):
    """A stored file that is corrupt, unfinished or made by other code (and therefore redone)."""


def write_parquet(path: Path, frame: pd.DataFrame) -> Path:
    """Write `frame` atomically (same data -> byte-identical file)."""
    return atomic_write(path, lambda tmp: frame.to_parquet(tmp, index=False, engine="pyarrow"))


def read_parquet(path: Path, **kwargs: Any) -> pd.DataFrame:
    return pd.read_parquet(path, engine="pyarrow", **kwargs)


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def chunk_name(seeds: list[int]) -> str:
    """A chunk's identity from its seeds alone: ``seeds-<first>-<last>-n<count>-<hash>``."""
    seeds = sorted(int(s) for s in seeds)
    return f"seeds-{seeds[0]:04d}-{seeds[-1]:04d}-n{len(seeds)}-{config_hash(seeds, 8)}"


# ----------------------------------------------------------------------------- schemas


def episodes_frame(rows: list[dict], names: list[str]) -> pd.DataFrame:
    """The episodes table of one chunk: one row per (seed, episode), start components by name."""
    episodes = pd.DataFrame({
        "seed": np.array([r["seed"] for r in rows], dtype=np.int64),
        "episode": np.array([r["episode"] for r in rows], dtype=np.int64),
        "return": np.array([r["return"] for r in rows], dtype=np.float64),
        "length": np.array([r["length"] for r in rows], dtype=np.int64),
        "steps": np.array([r["steps"] for r in rows], dtype=np.int64),
        "explored": pd.array([r["explored"] for r in rows], dtype="boolean"),
        "start_epsilon": np.array([r["start_epsilon"] for r in rows], dtype=np.float64),
        "dqn_epsilon": np.array([r["dqn_epsilon"] for r in rows], dtype=np.float64),
    })
    starts = np.array([r["start"] for r in rows], dtype=np.float64)
    for j, name in enumerate(names):
        episodes[f"start_{name}"] = starts[:, j]
    return episodes.sort_values(["seed", "episode"], kind="stable").reset_index(drop=True)


def states_frame(batches: list[dict]) -> pd.DataFrame:
    """The stored visited states of one chunk: seed, episode (the batch's last), s0.., Q, and
    ``step`` (each state's step in its episode) and ``state_episode`` (its own episode) where the
    recorder kept them."""
    parts = []
    for b in batches:
        part = pd.DataFrame(b["states"], columns=[f"s{j}" for j in range(b["states"].shape[1])])
        part.insert(0, "episode", np.int64(b["episode"]))
        part.insert(0, "seed", np.int64(b["seed"]))
        part["q_first_action"] = b["q_first_action"].astype(np.float64)
        for name in ("step", "state_episode"):
            if name in b:
                part[name] = b[name].astype(np.int64)
        parts.append(part)
    states = pd.concat(parts, ignore_index=True)
    return states.sort_values(["seed", "episode"], kind="stable").reset_index(drop=True)


def state_columns(frame: pd.DataFrame) -> list[str]:
    return [c for c in frame.columns if c.startswith("s") and c[1:].isdigit()]


# ----------------------------------------------------------------------------- chunks


class _Chunks:
    """Chunk files with manifests in one folder (training or coverage)."""

    def __init__(self, folder: Path, kinds: tuple[str, ...]) -> None:
        self.folder, self.kinds = folder, kinds

    def files(self, name: str) -> dict[str, Path]:
        return {kind: self.folder / f"{name}.{kind}" for kind in self.kinds}

    def write(self, seeds: list[int], code: str, writers: dict[str, Any], **meta: Any) -> str:
        """Write each kind with ``writers[kind](path)``, then the manifest."""
        name = chunk_name(seeds)
        manifest = self.folder / f"{name}.json"
        if manifest.exists():
            manifest.unlink()  # the files below are about to change
        digests = {}
        for kind, path in self.files(name).items():
            writers[kind](path)
            digests[kind] = sha256(path)
        write_json(manifest, {"seeds": sorted(int(s) for s in seeds), "code": code,
                              "files": digests, **meta})
        return name

    def valid(self, code: str | None, reuse_stale: bool = False) -> dict[str, dict]:
        """name -> manifest of every complete chunk made by `code` (None: by any code, without
        a word; see the module docstring)."""
        out = {}
        for manifest in sorted(self.folder.glob("*.json")) if self.folder.exists() else []:
            name = manifest.name[:-len(".json")]
            problem, meta = self._check(name, manifest)
            if problem is None and code is not None and meta["code"] != code:
                if reuse_stale:
                    warnings.warn(f"{manifest}: made by other code ({meta['code']}, now {code}); "
                                  "reused because reuse_stale=True", StoreWarning, stacklevel=3)
                else:
                    problem = (f"made by other code ({meta['code']}, now {code}): recomputed "
                               "(pass reuse_stale=True to reuse it)")
            if problem is not None:
                warnings.warn(f"{manifest}: {problem}", StoreWarning, stacklevel=3)
                manifest.unlink()
                continue
            out[name] = meta
        _check_disjoint(out, self.folder)
        return out

    def _check(self, name: str, manifest: Path) -> tuple[str | None, dict]:
        try:
            files = self.files(name)
            stamp = tuple(_stat(p) for p in (manifest, *files.values()))
            if stamp in _VERIFIED:  # checked before and untouched since: no second hashing
                return None, _VERIFIED[stamp]
            meta = json.loads(manifest.read_text())
            for kind, path in files.items():
                if not path.exists():
                    return f"its file {path.name} is missing: redone", meta
                if sha256(path) != meta["files"][kind]:
                    return f"its file {path.name} does not match its manifest: redone", meta
            _VERIFIED[stamp] = meta
            return None, meta
        except (OSError, ValueError, KeyError, TypeError) as err:
            return f"unreadable manifest ({err}): redone", {}


_VERIFIED: dict[tuple, dict] = {}
"""Manifests whose files matched, by the (path, size, mtime) of the manifest and its files: a sweep
asks for the complete chunks many times, and hashing every file each time is the costly part."""


def _stat(path: Path) -> tuple:
    try:
        st = path.stat()
        return (str(path), st.st_size, st.st_mtime_ns)
    except FileNotFoundError:
        return (str(path), None, None)


def _check_disjoint(chunks: dict[str, dict], folder: Path) -> None:
    seen: dict[int, str] = {}
    for name, meta in chunks.items():
        for seed in meta["seeds"]:
            if seed in seen:
                raise RuntimeError(f"{folder}: seed {seed} is in two complete chunks, "
                                   f"{seen[seed]} and {name}; remove one of them")
            seen[seed] = name


def _merge(parts: list[pd.DataFrame], keys: list[str], path: Path) -> None:
    parts = [p for p in parts if len(p)]
    if not parts:
        return
    frame = pd.concat(parts, ignore_index=True).sort_values(keys, kind="stable")
    write_parquet(path, frame.reset_index(drop=True))


class RunStore:
    """Paths and validated reads/writes of one run directory."""

    def __init__(self, root: str | Path, env: str, method: str, train_hash: str) -> None:
        self.dir = Path(root) / env / method / train_hash
        self.chunks = self.dir / "chunks"
        self._training = _Chunks(self.chunks, ("episodes.parquet", "states.parquet", "networks.pt",
                                               "greedy.parquet"))

    @classmethod
    def of(cls, root: str | Path, config: Any) -> "RunStore":
        """The store of a `TrainConfig`."""
        return cls(root, config.env, config.method, config.hash)

    def write_config(self, config: dict) -> None:
        write_json(self.dir / "config.json", config)

    # ------------------------------------------------------------------ training chunks

    def complete(self, code: str | None, reuse_stale: bool = False) -> dict[str, dict]:
        """name -> manifest of every complete training chunk made by `code` (None: any)."""
        return self._training.valid(code, reuse_stale)

    def finished_seeds(self, code: str, reuse_stale: bool = False) -> set[int]:
        return {s for meta in self.complete(code, reuse_stale).values() for s in meta["seeds"]}

    def write_chunk(self, seeds: list[int], code: str, episodes: pd.DataFrame,
                    states: pd.DataFrame, networks: dict[str, Any], greedy: pd.DataFrame,
                    timing: dict[str, Any] | None = None) -> str:
        """Write a training chunk; `timing` (``seconds``: the pool task's wall time, ``job``:
        its id) goes into the manifest, for `benchmarks/scaling.py` only: no result reads it."""
        import torch

        return self._training.write(seeds, code, {
            "episodes.parquet": lambda p: write_parquet(p, episodes),
            "states.parquet": lambda p: write_parquet(p, states),
            "networks.pt": lambda p: atomic_write(p, lambda tmp: torch.save(networks, tmp)),
            "greedy.parquet": lambda p: write_parquet(p, greedy),
        }, **({"timing": timing} if timing else {}))

    def merge(self, code: str, reuse_stale: bool = False) -> None:
        """Merge every complete chunk into ``episodes.parquet``, ``states.parquet`` and
        ``greedy.parquet``."""
        names = sorted(self.complete(code, reuse_stale))
        for kind, keys in (("episodes", ["seed", "episode"]), ("states", ["seed", "episode"]),
                           ("greedy", ["seed", "steps", "eval"])):
            parts = [read_parquet(self.chunks / f"{n}.{kind}.parquet") for n in names]
            _merge(parts, keys, self.dir / f"{kind}.parquet")

    def states(self, seeds: list[int]) -> tuple[pd.DataFrame, dict[int, str]]:
        """The stored states of `seeds` from their complete chunks (the sweep has checked their
        code), and seed -> digest of the states file each came from."""
        wanted, parts, digests = set(seeds), [], {}
        for name, meta in sorted(self.complete(code=None).items()):
            if wanted & set(meta["seeds"]):
                parts.append(read_parquet(self.chunks / f"{name}.states.parquet",
                                          filters=[("seed", "in", sorted(wanted))]))
                digests.update({s: meta["files"]["states.parquet"] for s in meta["seeds"]
                                if s in wanted})
        missing = wanted - set(digests)
        if missing:
            raise FileNotFoundError(f"{self.dir}: no stored states for seeds {sorted(missing)}")
        return pd.concat(parts, ignore_index=True), digests

    def networks(self, which: str = "final") -> dict[int, dict[str, Any]]:
        """seed -> the weights ``p0, p1, ...`` (tensors with a leading axis of 1) of its final
        network, or with ``which="best"`` of its best snapshot (`TrainConfig.keep_best`), from
        every complete chunk."""
        import torch

        if which not in ("final", "best"):
            raise ValueError(f"which={which!r}: choose 'final' or 'best'")
        prefix, out = ("" if which == "final" else "best_"), {}
        for name in sorted(self.complete(code=None)):
            stacked = torch.load(self.chunks / f"{name}.networks.pt", weights_only=True)
            seeds = stacked.pop("seeds").tolist()
            layers = {key[len(prefix):]: t for key, t in stacked.items()
                      if key.startswith(prefix + "p") and key[len(prefix) + 1:].isdigit()}
            if not layers:
                raise ValueError(f"{self.dir}: chunk {name} stores no {which} networks (train "
                                 "with TrainConfig(keep_best=n) to keep the best snapshot)")
            for row, seed in enumerate(seeds):
                out[int(seed)] = {key: t[row:row + 1] for key, t in layers.items()}
        return out

    # ------------------------------------------------------------------ coverage

    def coverage_dir(self, coverage_hash: str) -> Path:
        return self.dir / "coverage" / coverage_hash

    def _coverage(self, coverage_hash: str) -> _Chunks:
        return _Chunks(self.coverage_dir(coverage_hash) / "chunks",
                       ("coverage.parquet", "embeddings.parquet"))

    def finished_coverage(self, coverage_hash: str, code: str | None, states_digests: dict[int, str],
                          reuse_stale: bool = False) -> set[int]:
        """Seeds whose complete coverage chunk was made by `code` from the states files whose
        digest is ``states_digests[seed]`` (so retrained runs are measured again)."""
        done = set()
        for meta in self._coverage(coverage_hash).valid(code, reuse_stale).values():
            if all(meta.get("states", {}).get(str(s)) == states_digests.get(s)
                   for s in meta["seeds"]):
                done.update(meta["seeds"])
        return done

    def write_coverage_chunk(self, coverage_hash: str, seeds: list[int], code: str,
                             coverage: pd.DataFrame, embeddings: pd.DataFrame,
                             states_digests: dict[int, str],
                             timing: dict[str, Any] | None = None) -> str:
        """Write a coverage chunk; `timing` as in `write_chunk`."""
        return self._coverage(coverage_hash).write(seeds, code, {
            "coverage.parquet": lambda p: write_parquet(p, coverage),
            "embeddings.parquet": lambda p: write_parquet(p, embeddings),
        }, states={str(s): states_digests[s] for s in seeds},
            **({"timing": timing} if timing else {}))

    def merge_coverage(self, coverage_hash: str, code: str, reuse_stale: bool = False) -> None:
        chunks = self._coverage(coverage_hash)
        names = sorted(chunks.valid(code, reuse_stale))
        folder = self.coverage_dir(coverage_hash)
        for kind, keys in (("coverage", ["seed", "mode", "cell_size", "episode"]),
                           ("embeddings", ["seed", "mode", "episode"])):
            parts = [read_parquet(chunks.folder / f"{n}.{kind}.parquet") for n in names]
            _merge(parts, keys, folder / f"{kind}.parquet")

    def seed_digests(self) -> dict[int, str]:
        """seed -> digest of the states file of its complete training chunk."""
        return {s: meta["files"]["states.parquet"]
                for meta in self.complete(code=None).values() for s in meta["seeds"]}


# ----------------------------------------------------------------------------- reference maps


class ReferenceCache:
    """The env's reference maps, ``<root>/<env>/reference/<key hash>/map.parquet + map.json``."""

    def __init__(self, root: str | Path, env: str, key_hash: str) -> None:
        folder = Path(root) / env / "reference" / key_hash
        self.table, self.info = folder / "map.parquet", folder / "map.json"

    def save(self, arrays: dict, meta: dict) -> None:
        states, embedding = arrays["states"], arrays["embedding"]
        frame = pd.DataFrame(states, columns=[f"s{j}" for j in range(states.shape[1])])
        frame["x"], frame["y"] = embedding[:, 0], embedding[:, 1]
        write_parquet(self.table, frame)
        write_json(self.info, {**meta, "mean": arrays["mean"], "scale": arrays["scale"],
                               "perplexity": arrays["perplexity"], "table": sha256(self.table)})

    def load(self) -> dict | None:
        """The saved arrays, or None when absent; a table that does not match its record is named
        in a warning and treated as absent."""
        if not (self.table.exists() and self.info.exists()):
            return None
        try:
            meta = json.loads(self.info.read_text())
            if meta.get("table") != sha256(self.table):
                raise ValueError("map.parquet does not match map.json")
            frame = read_parquet(self.table)
        except (OSError, ValueError, KeyError) as err:
            warnings.warn(f"{self.table.parent}: {err}; refitted", StoreWarning, stacklevel=2)
            return None
        return {"states": frame[state_columns(frame)].to_numpy(np.float64),
                "embedding": frame[["x", "y"]].to_numpy(np.float64),
                "mean": np.asarray(meta["mean"]), "scale": np.asarray(meta["scale"]),
                "perplexity": float(meta["perplexity"])}
