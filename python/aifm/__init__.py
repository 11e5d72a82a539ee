"""aifm: a deterministic flapping-wing micro air vehicle simulator for reinforcement learning.

``import aifm`` registers the Gymnasium environments ``AIFM/Tethered-v0``, ``AIFM/Cruise-v0``
and ``AIFM/Heading-v0``; ``gymnasium.make("aifm:AIFM/Heading-v0")`` works without the import.
"""

from __future__ import annotations

import json
from typing import Any

from . import _core
from ._errors import ActionError, AifmError, ConfigError, ResetNeeded, TrimError
from .env import ENV_IDS, TASKS, AifmEnv

__version__ = "0.1.0"

__all__ = [
    "AifmEnv",
    "AifmError",
    "ActionError",
    "ConfigError",
    "ResetNeeded",
    "TrimError",
    "ENV_IDS",
    "TASKS",
    "default_config",
    "register_envs",
    "Baseline",
]


def default_config(task: str) -> dict[str, Any]:
    """The full default configuration of a task (every key :class:`AifmEnv` accepts)."""
    return json.loads(_core.default_config_json(task))


class Baseline:
    """The task's classical baseline controller (comb-filtered PID), used like a policy:
    ``action = Baseline(env).act(obs)``. Call :meth:`reset` at every episode start."""

    def __init__(self, env: Any) -> None:
        base = env.unwrapped
        trim = base.trim["throttle"] if base.trim else 0.55
        self._ctl = _core.Baseline(
            base.task, trim, base._core.control_dt, base.observation_space.shape[0]
        )

    def reset(self) -> None:
        self._ctl.reset()

    def act(self, obs: Any) -> Any:
        import numpy as np

        a = self._ctl.act(np.ascontiguousarray(obs, dtype=np.float32))
        return np.array(a, dtype=np.float32)


def register_envs() -> None:
    """Register the environments with Gymnasium (idempotent).

    The registered ``max_episode_steps`` is the core's default time limit, so Gymnasium's
    ``TimeLimit`` and the core truncate at the same step. To change the episode length pass it
    to aifm (``gymnasium.make(id, config={"max_episode_steps": N})`` or
    ``AifmEnv(max_episode_steps=N)``): ``gymnasium.make(id, max_episode_steps=N)`` is consumed by
    Gymnasium's own wrapper, which the core cannot see (its last step would then lack
    ``is_success``); wrap with :class:`aifm.wrappers.SyncTimeLimit` if you must use it."""
    import gymnasium

    for task, env_id in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        limit = json.loads(_core.default_config_json(task))["max_episode_steps"]
        gymnasium.register(
            id=env_id,
            entry_point="aifm.env:AifmEnv",
            kwargs={"task": task},
            max_episode_steps=limit,
            vector_entry_point="aifm.vector:AifmVectorEnv",
        )


register_envs()
