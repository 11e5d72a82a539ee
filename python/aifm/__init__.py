"""aifm: a deterministic flapping-wing micro air vehicle simulator for reinforcement learning.

``import aifm`` registers the Gymnasium environments ``AIFM/Tethered-v0``, ``AIFM/Cruise-v0``
and ``AIFM/Heading-v0``; ``gymnasium.make("aifm:AIFM/Heading-v0")`` works without the import.

The package is in layers, each importing only from those below it (``docs/architecture.md``):
the core and errors, :mod:`aifm.config`, :mod:`aifm.viz` (frames), :mod:`aifm.envs`, the
transports (:mod:`aifm.sb3`, :mod:`aifm.shm`), :mod:`aifm.runs`, :mod:`aifm.evaluation`,
:mod:`aifm.ray`, :mod:`aifm.training` and :mod:`aifm.cli`.
"""

from __future__ import annotations

from ._provenance import __version__, warn_if_stale
from .envs.baseline import Baseline
from .envs.env import AifmEnv
from .envs.registry import ENV_IDS, TASKS, default_config, register_envs
from .errors import (
    ActionError,
    ActionTypeError,
    AifmError,
    AsyncOrderError,
    ConfigError,
    MissingDependency,
    ResetMaskError,
    ResetMaskTypeError,
    ResetNeeded,
    ShmError,
    TrimError,
)

__all__ = [
    "ENV_IDS",
    "TASKS",
    "ActionError",
    "ActionTypeError",
    "AifmEnv",
    "AifmError",
    "AsyncOrderError",
    "Baseline",
    "ConfigError",
    "MissingDependency",
    "ResetMaskError",
    "ResetMaskTypeError",
    "ResetNeeded",
    "ShmError",
    "TrimError",
    "__version__",
    "default_config",
    "register_envs",
]

warn_if_stale()
register_envs()
