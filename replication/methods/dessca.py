"""DESSCA as a start-state method, run from its own package (``dessca``, Schenke & Wallscheid,
arXiv 2105.08990): each episode starts where a kernel density estimate of the states visited so
far falls furthest below a reference density (uniform over the box).

`DesscaStartSelector` follows the `replication.starts.StartSelector` protocol and adds
``observe(states)``: the lockstep loop feeds it the abstraction of the states each episode
visited (DESSCA's paper feeds visited states, not only the starts), at most `states_per_episode`
of them per episode by a seeded subsample, into a ring buffer of `buffer_size` states (DESSCA's
own ``buffer_size``), so its cost per proposal stays bounded over 1000 episodes.

* discrete mode (``disc_resolution``): DESSCA's own grid KDE; deterministic. The `dessca`
  method uses it on every env (`replication.methods.dessca_resolution`: 20 x 20 cells in a 2-D
  box, 3 per dimension in highway's 9-D box);
* continuous mode (``disc_resolution=None``): kalepy's KDE and pyswarms' particle swarm; kept for
  `proposal_cost`, which measures what it would cost instead.

**Quiet.** pyswarms' default logging setup (run when it is imported and when DESSCA builds its
swarm) writes
``report.log`` into the working directory and reconfigures logging; the selector builds the model
with pyswarms' documented ``LOG_CFG`` pointing at a configuration that sends its records nowhere.

**Reproducible.** The package and pyswarms draw from numpy's global random state. Every call into
them runs inside `_isolated`: the global state is swapped for this selector's own
``RandomState`` (seeded from the selector's seed) and put back afterwards, so selectors never
share a stream and code outside sees no change.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from replication.starts import SelectorBase
from replication.validation import check_int, check_positive, check_seed

__all__ = ["DesscaStartSelector", "DEFAULT_BANDWIDTH", "DEFAULT_RESOLUTION", "proposal_cost"]

DEFAULT_BANDWIDTH = 0.1
"""DESSCA's default kernel bandwidth (relative to the box; the package: "a bandwidth of 0.1
yielded empirically good results")."""

DEFAULT_RESOLUTION = 20
"""Grid cells per dimension in discrete mode (400 cells in CartPole's 2-D box)."""


_QUIET_LOGGING = """version: 1
disable_existing_loggers: false
handlers:
  none: {class: logging.NullHandler}
loggers:
  pyswarms: {handlers: [none], propagate: false}
"""


@contextlib.contextmanager
def _quiet_pyswarms():
    """pyswarms' ``LOG_CFG`` set, for the block, to a logging configuration without handlers."""
    path = Path(tempfile.gettempdir()) / "coverage-drl-pyswarms-logging.yaml"
    if not path.exists() or path.read_text() != _QUIET_LOGGING:
        path.write_text(_QUIET_LOGGING)
    before = os.environ.get("LOG_CFG")
    os.environ["LOG_CFG"] = str(path)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("LOG_CFG", None)
        else:
            os.environ["LOG_CFG"] = before


class DesscaStartSelector(SelectorBase):
    """Starts chosen by DESSCA's ``DesscaModel.sample_optimally`` (see the module docstring)."""

    def __init__(self, low: Any, high: Any, seed: Any = 0, *, disc_resolution: int | None = None,
                 bandwidth: float = DEFAULT_BANDWIDTH, buffer_size: int = 2000,
                 states_per_episode: int = 20) -> None:
        super().__init__(low, high)
        if disc_resolution is not None:
            check_int(disc_resolution, "disc_resolution", minimum=2)
        self.states_per_episode = check_int(states_per_episode, "states_per_episode", minimum=1)
        self._rng = np.random.default_rng(check_seed(seed))
        self._global = np.random.RandomState(self._rng.integers(2**32 - 1)).get_state()
        with self._isolated(), _quiet_pyswarms():
            from dessca import DesscaModel  # importing pyswarms configures its logging

            self.model = DesscaModel(np.c_[self.low, self.high].tolist(),
                                     bandwidth=check_positive(bandwidth, "bandwidth"),
                                     disc_resolution=disc_resolution,
                                     buffer_size=check_int(buffer_size, "buffer_size", minimum=10))

    @contextlib.contextmanager
    def _isolated(self):
        outer = np.random.get_state()
        np.random.set_state(self._global)
        try:
            yield
        finally:
            self._global = np.random.get_state()
            np.random.set_state(outer)

    def propose(self) -> np.ndarray:
        """The start DESSCA suggests (clipped into the box: the swarm's bounds are the box)."""
        with self._isolated():
            start = np.asarray(self.model.sample_optimally(), dtype=np.float64).ravel()
        return self._record(np.clip(start, self.low, self.high), True, np.nan)

    def observe(self, states: Any) -> None:
        """Feed visited states (n, d) of the abstraction (rows with NaN are dropped; at most
        `states_per_episode`, by a seeded subsample). Each state enters DESSCA's buffer."""
        states = np.asarray(states, dtype=np.float64).reshape(-1, len(self.low))
        states = np.clip(states[np.all(np.isfinite(states), axis=1)], self.low, self.high)
        if len(states) > self.states_per_episode:
            pick = self._rng.choice(len(states), size=self.states_per_episode, replace=False)
            states = states[np.sort(pick)]
        with self._isolated():
            for state in states:  # DESSCA's ring buffer takes one state per update
                self.model.update_coverage_pdf(state[:, None])


def proposal_cost(low: Any, high: Any, *, disc_resolution: int | None, visited: int = 2000,
                  proposals: int = 10, seed: int = 0) -> dict[str, float]:
    """What DESSCA adds to every episode once its buffer is full, over the box [low, high]: the
    seconds per proposal and per ``observe`` of one episode's states (`states_per_episode`),
    for a selector fed `visited` states (uniform over the box) episode by episode as in training
    (wall clock on this machine; means over `proposals` proposals and all the feeds)."""
    import time

    selector = DesscaStartSelector(low, high, seed=seed, disc_resolution=disc_resolution,
                                   buffer_size=visited)
    states = np.random.default_rng(seed).uniform(selector.low, selector.high,
                                                 size=(visited, len(selector.low)))
    chunks = np.array_split(states, max(1, visited // selector.states_per_episode))
    start = time.perf_counter()
    for chunk in chunks:
        selector.observe(chunk)
    observe = (time.perf_counter() - start) / len(chunks)
    start = time.perf_counter()
    for _ in range(check_int(proposals, "proposals", minimum=1)):
        selector.report(selector.propose(), 0.0)
    return {"seconds per proposal": (time.perf_counter() - start) / proposals,
            "seconds per episode's observe": observe}
