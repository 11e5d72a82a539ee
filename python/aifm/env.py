"""Old import path of :mod:`aifm.envs.env` (specs, pickles and code that name
``aifm.env:AifmEnv`` keep working); new code imports from :mod:`aifm.envs`."""

from __future__ import annotations

from ._validate import SEED_MAX, check_action_values, check_int, check_real
from .config import build_overrides, to_json
from .envs.env import AifmEnv
from .envs.registry import ENV_IDS, TASKS, task_of

__all__ = [
    "ENV_IDS",
    "SEED_MAX",
    "TASKS",
    "AifmEnv",
    "build_overrides",
    "check_action_values",
    "check_int",
    "check_real",
    "task_of",
    "to_json",
]
