"""`StartStateWrapper`: a gymnasium wrapper that closes the start-state loop for one env."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from replication.envs.adapters import StartStateAdapter
from replication.envs.catalog import check_reset

__all__ = ["StartStateWrapper"]


class StartStateWrapper(gym.Wrapper):
    """Choose each episode's start with a selector and report the episode's return back to it.

    At every reset (including the automatic resets of SB3's VecEnv and gymnasium's vector envs,
    which pass no options) the wrapper calls ``selector.propose()``, applies the start through
    `adapter`, and at the episode's end calls ``selector.report(start, episode_return)``.
    ``reset(options={"start_state": s})`` applies an explicit start instead and reports nothing
    (for evaluation).

    The wrapper is stateful by design: every reset advances the selector, so two
    ``reset(seed=123)`` calls give different starts. ``seed`` seeds the environment (velocities,
    traffic), not the selector, which is seeded when it is built. Spaces and the step signature
    are gymnasium's, unchanged. The info of ``reset`` holds ``start_state`` (the start applied)
    and ``start_source`` (``"selector"`` or ``"explicit"``). Every reset's observation is checked
    (`replication.envs.catalog.check_reset`): inside the observation space, and showing the start
    applied where the adapter can read it back; a mismatch is a `StartMismatch` naming the env,
    never a silently wrong observation.

    Example:

        >>> from replication.envs.catalog import make_env
        >>> from replication.envs.wrappers import StartStateWrapper
        >>> from replication.starts import StartStateSelector
        >>> env, adapter = make_env("CartPole-v1")
        >>> selector = StartStateSelector(adapter.low, adapter.high, root=adapter.root, seed=0)
        >>> env = StartStateWrapper(env, selector, adapter)
        >>> obs, info = env.reset(seed=0)
        >>> info["start_source"], info["start_state"].shape
        ('selector', (2,))
    """

    def __init__(self, env: gym.Env, selector: Any, adapter: StartStateAdapter) -> None:
        super().__init__(env)
        for method in ("propose", "report"):
            if not callable(getattr(selector, method, None)):
                raise TypeError(f"selector must have a .{method}() method, got {selector!r}")
        if hasattr(selector, "low") and (
            np.shape(selector.low) != adapter.low.shape
            or not np.allclose(selector.low, adapter.low)
            or not np.allclose(selector.high, adapter.high)
        ):
            raise ValueError(
                f"selector box [{selector.low}, {selector.high}] differs from the adapter's "
                f"[{adapter.low}, {adapter.high}]"
            )
        self.selector = selector
        self.adapter = adapter
        self._start: np.ndarray | None = None
        self._return = 0.0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        explicit = options.pop("start_state", None)
        if explicit is not None:
            start, source, self._start = explicit, "explicit", None
        else:
            start = self._start = self.selector.propose()
            source = "selector"
        self._return = 0.0
        obs, info = self.adapter.reset(self.env, start, seed=seed, options=options or None)
        check_reset(self.env, self.adapter, obs, info.get("start_state", start))
        return obs, {**info, "start_source": source}

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._return += float(reward)
        if (terminated or truncated) and self._start is not None:
            self.selector.report(self._start, self._return)
            info = {**info, "reported_return": self._return}
            self._start = None
        return obs, reward, terminated, truncated, info
