"""Gymnasium environments over the Rust core.

* :mod:`~aifm.envs.registry` — the task ↔ env-id table and the Gymnasium registration;
* :mod:`~aifm.envs.env` — :class:`AifmEnv`, one vehicle and task;
* :mod:`~aifm.envs.vector` — :class:`AifmVectorEnv`, N envs in one Rust batch;
* :mod:`~aifm.envs.async_vector` — :class:`AifmAsyncVectorEnv`, EnvPool's ``send``/``recv``;
* :mod:`~aifm.envs.wrappers` — the registered :class:`SyncTimeLimit`;
* :mod:`~aifm.envs.baseline` — :class:`Baseline`, the task's classical controller;
* :mod:`~aifm.envs.shards` — the split of a batch over workers (shm servers, Ray actors).
"""

from __future__ import annotations

from .async_vector import AifmAsyncVectorEnv
from .baseline import Baseline
from .env import AifmEnv
from .registry import ENV_IDS, TASKS, default_config, register_envs, task_of
from .vector import AifmVectorEnv
from .wrappers import SyncTimeLimit

__all__ = [
    "ENV_IDS",
    "TASKS",
    "AifmAsyncVectorEnv",
    "AifmEnv",
    "AifmVectorEnv",
    "Baseline",
    "SyncTimeLimit",
    "default_config",
    "register_envs",
    "task_of",
]
