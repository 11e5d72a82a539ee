"""Vector environments served over shared memory (iceoryx2) by ``aifm-server`` processes.

* :mod:`~aifm.shm.vector` — :class:`ShmVectorEnv` (Gymnasium), the :class:`Launcher` of the
  server processes, the shard plan and the transport's errors;
* :mod:`~aifm.shm.sb3` — :class:`ShmVecEnv`, the stable-baselines3 ``VecEnv`` (loaded on first
  use of ``aifm.shm.ShmVecEnv``: it needs stable-baselines3);
* :mod:`~aifm.shm.serve` — serving a run from this process (``aifm serve``).
"""

from __future__ import annotations

from typing import Any

from .serve import serve
from .vector import (
    Launcher,
    ProtocolMismatch,
    ServerGone,
    ShardBusy,
    ShmError,
    ShmTimeout,
    ShmVectorEnv,
    bundled_server,
    domain,
    new_run_id,
    plan_shards,
    server_command,
)

__all__ = [
    "Launcher",
    "ProtocolMismatch",
    "ServerGone",
    "ShardBusy",
    "ShmError",
    "ShmTimeout",
    "ShmVecEnv",
    "ShmVectorEnv",
    "bundled_server",
    "domain",
    "new_run_id",
    "plan_shards",
    "serve",
    "server_command",
]


def __getattr__(name: str) -> Any:
    # the SB3 VecEnv needs stable-baselines3, an optional extra: its module loads on first use
    if name == "ShmVecEnv":
        from .sb3 import ShmVecEnv

        return ShmVecEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
