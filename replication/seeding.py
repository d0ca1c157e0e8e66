"""One seed, split into named random streams.

Every random decision in the project draws from a stream derived here, so that a run is
reproducible from its single integer seed and streams never overlap by accident:
``stream(seed, "coverage/subsample", 3)`` is always the same sequence, independent of any
other stream of the same seed.
"""

from __future__ import annotations

import zlib

import numpy as np

__all__ = ["stream", "rng", "int_seed"]


def _check_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an int, got {seed!r} of type {type(seed).__name__}")
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    return int(seed)


def stream(seed: int, name: str, *index: int) -> np.random.SeedSequence:
    """The `SeedSequence` of the stream called `name` (optionally indexed) of `seed`.

    The name is hashed with CRC-32, a stable function (unlike Python's ``hash``), into the
    sequence's spawn key, so the mapping is the same on every machine and Python version.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"stream name must be a non-empty string, got {name!r}")
    key = (zlib.crc32(name.encode()),) + tuple(int(i) for i in index)
    return np.random.SeedSequence(_check_seed(seed), spawn_key=key)


def rng(seed: int, name: str, *index: int) -> np.random.Generator:
    """A numpy `Generator` on the named stream (see `stream`)."""
    return np.random.default_rng(stream(seed, name, *index))


def int_seed(seed: int, name: str, *index: int) -> int:
    """A 31-bit integer drawn from the named stream, for libraries that take an int seed."""
    return int(stream(seed, name, *index).generate_state(1, dtype=np.uint32)[0] >> 1)
