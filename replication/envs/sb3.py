"""stable-baselines3 interop: APC of any SB3 model's visited states.

``model.learn(total_timesteps, callback=CoverageCallback(tracker, k=100))`` feeds the states the
model's environments visited into a `CoverageTracker` every `k` finished episodes (counted over
all of the VecEnv's sub-environments) and logs ``coverage/apc`` to the SB3 logger. Start states
are chosen with `replication.envs.wrappers.StartStateWrapper`, which works under SB3's VecEnvs as is.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from replication.coverage import CoverageTracker
from replication.validation import check_int

__all__ = ["CoverageCallback"]


class CoverageCallback(BaseCallback):
    """Every `k` episodes, add the states visited in them to `tracker` (APC history in
    ``.apc_history``: one ``(timesteps, episodes, apc)`` tuple per batch, APC as a fraction of
    the cells in [0, 1]; the project's tables and figures print it in %).

    Example:

        >>> from replication.coverage import CoverageTracker
        >>> from replication.envs.sb3 import CoverageCallback
        >>> from stable_baselines3 import DQN
        >>> callback = CoverageCallback(CoverageTracker(cell_size=2.0, mode="per-batch", seed=0), k=5)
        >>> _ = DQN("MlpPolicy", "CartPole-v1", learning_starts=50, seed=0).learn(300, callback=callback)
        >>> len(callback.apc_history) > 0
        True
    """

    def __init__(self, tracker: CoverageTracker, k: int = 100, verbose: int = 0) -> None:
        super().__init__(verbose)
        if not isinstance(tracker, CoverageTracker):
            raise TypeError(f"tracker must be a CoverageTracker, got {type(tracker).__name__}")
        self.tracker = tracker
        self.k = check_int(k, "k", minimum=1)
        self.episodes = 0
        self.apc_history: list[tuple[int, int, float]] = []
        self._states: list[np.ndarray] = []

    def _on_step(self) -> bool:
        last = self.model._last_obs  # the observation each env acted on in this step
        if isinstance(last, dict):
            raise TypeError("CoverageCallback needs array observations, got a Dict space")
        self._states.append(np.asarray(last, dtype=np.float64).reshape(len(last), -1))
        finished = int(np.sum(self.locals["dones"]))
        before = self.episodes // self.k
        self.episodes += finished
        if self.episodes // self.k > before:
            apc = self.tracker.add_batch(np.concatenate(self._states))
            self._states = []
            self.apc_history.append((self.num_timesteps, self.episodes, apc))
            self.logger.record("coverage/apc", apc)
            if self.verbose:
                print(f"episode {self.episodes}: APC {apc:.4f}")
        return True
