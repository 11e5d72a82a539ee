"""The tasks and their Gymnasium ids, and their registration with Gymnasium.

One table (:data:`ENV_IDS`) maps the core's task names to the registered ids; every entry
point accepts either (:func:`task_of`). The registered specs point at
:class:`aifm.envs.env.AifmEnv` and :class:`aifm.envs.vector.AifmVectorEnv`; the strings stored
by earlier releases (``aifm.env:AifmEnv``, ``aifm.vector:AifmVectorEnv``) still resolve.
"""

from __future__ import annotations

import json
from typing import Any

import gymnasium

from .. import _core
from .._errors import ConfigError
from .wrappers import registered_wrappers

__all__ = ["ENV_IDS", "TASKS", "default_config", "register_envs", "task_of"]

TASKS = ("tethered", "cruise", "heading")
ENV_IDS = {"tethered": "AIFM/Tethered-v0", "cruise": "AIFM/Cruise-v0", "heading": "AIFM/Heading-v0"}

#: Where the registered specs point (strings stored in specs and pickles).
ENTRY_POINT = "aifm.envs.env:AifmEnv"
VECTOR_ENTRY_POINT = "aifm.envs.vector:AifmVectorEnv"


def task_of(env: str) -> str:
    """The task of an env id (``"AIFM/Heading-v0"``, ``"aifm:AIFM/Heading-v0"``) or task name
    (``"heading"``); raises :class:`ConfigError` for anything else."""
    if isinstance(env, str):
        e = env.removeprefix("aifm:")
        if e in TASKS:
            return e
        for task, env_id in ENV_IDS.items():
            if e == env_id:
                return task
    raise ConfigError(
        f"unknown environment {env!r}: expected a task name ({', '.join(TASKS)}) "
        f"or an env id ({', '.join(ENV_IDS.values())})"
    )


def default_config(task: str) -> dict[str, Any]:
    """The full default configuration of a task (every key :class:`aifm.AifmEnv` accepts);
    ``task`` is a task name (``"heading"``) or an env id (``"AIFM/Heading-v0"``)."""
    config: dict[str, Any] = json.loads(_core.default_config_json(task_of(task)))
    return config


def register_envs() -> None:
    """Register the environments with Gymnasium (idempotent).

    The registered ``max_episode_steps`` is the core's default time limit, and the registered
    additional wrapper :class:`aifm.envs.wrappers.SyncTimeLimit` keeps the core's limit equal to
    Gymnasium's ``TimeLimit``: ``gymnasium.make(id, max_episode_steps=N)`` and
    ``gymnasium.make(id, config={"max_episode_steps": N})`` end episodes at the same step,
    with ``is_success`` and the metrics in the last ``info``. ``gymnasium.make_vec`` still
    returns the native :class:`aifm.envs.vector.AifmVectorEnv` (which takes ``max_episode_steps``
    itself)."""
    for task, env_id in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        limit = json.loads(_core.default_config_json(task))["max_episode_steps"]
        gymnasium.register(
            id=env_id,
            entry_point=ENTRY_POINT,
            kwargs={"task": task},
            max_episode_steps=limit,
            additional_wrappers=registered_wrappers(limit),
            vector_entry_point=VECTOR_ENTRY_POINT,
        )
