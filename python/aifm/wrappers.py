"""Wrappers registered with the environments."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["SyncTimeLimit"]


class SyncTimeLimit(
    gym.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray], gym.utils.RecordConstructorArgs
):
    """Keep the core's episode length equal to the ``TimeLimit`` below it.

    ``gymnasium.make(id, max_episode_steps=N)`` consumes ``N`` for its own ``TimeLimit``
    wrapper, so the environment never sees it. This wrapper (registered as an additional
    wrapper, applied outside ``TimeLimit``) passes the limit down at every reset, so the core
    truncates at the same step and that step's ``info`` carries ``is_success`` and the metrics.
    """

    def __init__(self, env: gym.Env[np.ndarray, np.ndarray]) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        spec = self.env.spec
        if spec is not None and spec.max_episode_steps is not None:
            setter = getattr(self.env.unwrapped, "set_time_limit", None)
            if setter is not None:
                setter(spec.max_episode_steps)
        return self.env.reset(seed=seed, options=options)
