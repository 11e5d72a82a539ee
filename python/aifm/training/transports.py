"""Where the training envs step: the SB3 ``VecEnv`` of each transport (the back end is
imported only when its transport is chosen; all give the same observations for a seed)."""

from __future__ import annotations

import os
from typing import Any

from .._extras import require_extra

__all__ = ["TRANSPORTS", "make_vec_env"]

TRANSPORTS = ("inproc", "shm", "ray")
"""``inproc`` (the native batch in this process), ``shm`` (``aifm-server`` processes over
shared memory) or ``ray`` (Ray actors)."""


def make_vec_env(
    transport: str,
    env_id: str,
    n: int,
    workers: int,
    seed: int,
    env_kwargs: dict[str, Any],
) -> Any:
    """The SB3 ``VecEnv`` of a transport (all give the same observations for a seed)."""
    if transport == "inproc":
        from ..sb3 import AifmVecEnv

        return AifmVecEnv(env_id, n_envs=n, num_threads=workers, seed=seed, env_kwargs=env_kwargs)
    if transport == "shm":
        count = workers or min(n, os.cpu_count() or 1)
        from ..shm.sb3 import ShmVecEnv

        return ShmVecEnv(env_id, n_envs=n, workers=min(count, n), seed=seed, env_kwargs=env_kwargs)
    require_extra("ray", "--transport ray")
    from ..ray.sb3 import RayVecEnv

    # 0: one actor per CPU of the cluster (not of this machine), at most one per env
    actors = min(workers, n) if workers else None
    return RayVecEnv(env_id, n_envs=n, num_actors=actors, seed=seed, env_kwargs=env_kwargs)
