"""Argument checks shared by every module: each names the offending argument and value.

Booleans are refused where numbers are expected (``True`` is an ``int`` in Python, and
``episodes=True`` is a typo, not a count).
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

__all__ = ["check_int", "check_positive", "check_fraction", "check_seed", "check_point",
           "Registry"]


def check_int(value: Any, what: str, minimum: int | None = None) -> int:
    """`value` as an int (at least `minimum`), or a TypeError / ValueError naming `what`."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{what} must be an int, got {value!r}")
    if minimum is not None and value < minimum:
        raise ValueError(f"{what} must be at least {minimum}, got {value}")
    return int(value)


def check_positive(value: Any, what: str) -> float:
    """`value` as a positive finite float, or an error naming `what`."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{what} must be a real number, got {value!r}")
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{what} must be a positive finite number, got {value!r}")
    return float(value)


def check_fraction(value: Any, what: str, *, low_open: bool = False) -> float:
    """`value` in [0, 1] (or (0, 1] with ``low_open``), or an error naming `what`."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{what} must be a real number, got {value!r}")
    ok = (0 < value <= 1) if low_open else (0 <= value <= 1)
    if not ok:
        raise ValueError(f"{what} must lie in {'(0, 1]' if low_open else '[0, 1]'}, got {value!r}")
    return float(value)


def check_seed(seed: Any) -> Any:
    """A non-negative int seed (or a `numpy.random.SeedSequence`, returned as is)."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"seed must be a non-negative int or a SeedSequence, got {seed!r}")
    return int(seed)


def check_point(point: Any, low: np.ndarray, high: np.ndarray, what: str,
                names: tuple[str, ...] | None = None) -> np.ndarray:
    """`point` as a finite float array of the box's shape inside ``[low, high]``, or a
    ValueError naming `what` (and, with `names`, the component that lies outside)."""
    point = np.atleast_1d(np.asarray(point, dtype=np.float64))
    if point.shape != low.shape:
        named = f" ({', '.join(names)})" if names else ""
        raise ValueError(f"{what} must have shape {low.shape}{named}, got {point.shape}")
    if not np.all(np.isfinite(point)):
        raise ValueError(f"{what} must be finite, got {point}")
    outside = (point < low) | (point > high)
    if outside.any():
        if names is None:
            raise ValueError(f"{what} {point} lies outside the box [{low}, {high}]")
        i = int(np.flatnonzero(outside)[0])
        raise ValueError(f"{what} component {names[i]}={point[i]} lies outside "
                         f"[{low[i]}, {high[i]}]")
    return point


class Registry(dict):
    """Plug-ins of one `kind` by name (start methods, learners, envs): each name is added once,
    and looking up an unknown one raises a ValueError naming the registered ones."""

    def __init__(self, kind: str) -> None:
        super().__init__()
        self.kind = kind

    def add(self, name: str, entry: Any) -> None:
        if name in self:
            raise ValueError(f"{self.kind} {name!r} is registered already")
        self[name] = entry

    def names(self) -> tuple[str, ...]:
        return tuple(self)

    def lookup(self, name: str) -> Any:
        if name not in self:
            raise ValueError(f"unknown {self.kind} {name!r}: choose one of {self.names()}")
        return self[name]
