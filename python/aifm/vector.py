"""Old import path of :mod:`aifm.envs.vector` (``aifm.vector:AifmVectorEnv`` in specs and
pickles keeps working); new code imports from :mod:`aifm.envs`."""

from __future__ import annotations

from .envs.vector import (
    MAX_ENVS,
    MODE_NAMES,
    AifmVectorEnv,
    check_actions,
    check_num_envs,
    check_num_threads,
    check_seeds,
    describe,
    max_threads,
    resolve_modes,
)

__all__ = [
    "MAX_ENVS",
    "MODE_NAMES",
    "AifmVectorEnv",
    "check_actions",
    "check_num_envs",
    "check_num_threads",
    "check_seeds",
    "describe",
    "max_threads",
    "resolve_modes",
]
