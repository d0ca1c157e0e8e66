"""A sweep's progress, as a person watches it: tqdm bars (widgets in JupyterLab, text
elsewhere) of trained runs, reference maps and measured runs, and one-line notes beside them."""

from __future__ import annotations

from typing import Any

__all__ = ["bar", "Bars", "say"]


def bar(progress: bool, total: int | None, unit: str, desc: str, position: int = 0) -> Any:
    """A tqdm bar (a widget in JupyterLab, text elsewhere), or None without `progress`."""
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, unit=unit, desc=desc, position=position)


_SAID: set = set()
"""The reuse notes this process has printed."""


class Bars:
    """A sweep's progress: a bar of trained runs (saying how many the store already held), one
    of the reference maps being fitted, and one of measured runs (in this process,
    ``per_episode``, training draws its own per-episode bar instead). A sweep with nothing to
    train says so in one line instead of a bar at 0."""

    def __init__(self, progress: bool, to_train: int, per_episode: bool = False,
                 reused: int = 0, where: str = "") -> None:
        self._measure: dict = {}
        self._fits: set = set()
        self.progress, self.per_episode = progress, progress and per_episode
        label = f"train ({reused} runs reused)" if reused else "train"
        self.train = (None if per_episode or not to_train
                      else bar(progress, to_train, "run", label))
        if progress and not to_train and reused and (reused, where) not in _SAID:
            _SAID.add((reused, where))  # once per process: a study's later sweeps only measure
            say(f"train: all {reused} runs reused, none trained now ({where})")
        self.maps = None
        self.measure = bar(progress, 0, "run", "measure", position=1)

    def fitting(self, fits: list) -> None:
        """The reference maps being fitted (each once per store, then cached)."""
        self._fits = set(fits)
        if fits:
            self.maps = bar(self.progress, len(fits), "map",
                             "fitting the reference map (once per store)", position=2)

    def fitted(self, future: Any) -> None:
        if future in self._fits:
            self._fits.discard(future)
            if self.maps is not None:
                self.maps.update(1)

    def trained(self, n: int) -> None:
        if self.train is not None:
            self.train.update(n)

    def measuring(self, future: Any, parts: list) -> Any:
        self._measure[future] = sum(len(s) for _, s in parts)
        if self.measure is not None:
            self.measure.total += self._measure[future]
            self.measure.refresh()
        return future

    def measured(self, future: Any) -> None:
        n = self._measure.pop(future, 0)
        if n and self.measure is not None:
            self.measure.update(n)

    def close(self) -> None:
        for bar in (self.train, self.maps, self.measure):
            if bar is not None:
                bar.close()


def say(line: str) -> None:
    """One line beside the progress bars (tqdm's, so a bar is not torn)."""
    from tqdm.auto import tqdm

    tqdm.write(line)
