"""The stable-baselines3 ``VecEnv`` over Ray actors (needs stable-baselines3 as well as Ray);
``aifm.ray.RayVecEnv`` loads this module on first use."""

from __future__ import annotations

from typing import Any

from ..envs.env import AifmEnv
from ..envs.registry import task_of, versioned
from ..envs.vector import check_num_envs, check_seeds
from ..sb3 import AifmVecEnv
from .vector import RayFacade, open_batch

__all__ = ["RayVecEnv"]


class RayVecEnv(RayFacade, AifmVecEnv):
    """SB3 ``VecEnv`` over Ray actors (the semantics of :class:`aifm.sb3.AifmVecEnv`).

    Args:
        env: env id or task name.
        n_envs: number of envs, 1..=2**20.
        num_actors, num_threads, num_cpus, actor_options, replay_limit,
            max_replacements, address, start_timeout, call_timeout: as for
            :class:`RayVectorEnv`.
        seed: env ``i`` is seeded with ``seed + i`` at the first reset.
        env_kwargs: configuration, as for :class:`aifm.AifmEnv`.
        render_mode: None or ``"rgb_array"``.

    ``num_actors``, ``shard_sizes``, ``replaced`` and ``actor_pids()`` as for
    :class:`RayVectorEnv`. Bad arguments raise :class:`aifm.ConfigError` before any actor
    starts; after :meth:`close`, ``reset`` and ``step`` raise it.
    """

    def __init__(
        self,
        env: str = "AIFM/Heading-v0",
        n_envs: int = 1,
        num_actors: int | None = None,
        num_threads: int = 1,
        seed: int | None = None,
        env_kwargs: dict[str, Any] | None = None,
        render_mode: str | None = None,
        *,
        num_cpus: float = 1.0,
        actor_options: dict[str, Any] | None = None,
        replay_limit: int = 10_000_000,
        max_replacements: int = 8,
        address: str | None = None,
        start_timeout: float = 120.0,
        call_timeout: float | None = None,
    ) -> None:
        n_envs = check_num_envs(n_envs, "n_envs")
        check_seeds(seed, n_envs)  # bad seeds fail here, before any actor starts
        kwargs = versioned(env, dict(env_kwargs or {}), (env_kwargs or {}).get("config"))
        self._proto = AifmEnv(task_of(env), render_mode=render_mode, **kwargs)
        ray_opts = dict(
            num_cpus=num_cpus,
            actor_options=actor_options,
            address=address,
            replay_limit=replay_limit,
            max_replacements=max_replacements,
            start_timeout=start_timeout,
            call_timeout=call_timeout,
        )
        self._batch, info = open_batch(
            env, n_envs, num_actors, num_threads, "same_step", kwargs, None, ray_opts
        )
        self._adopt(info["task"], n_envs, render_mode, seed)

    def close(self) -> None:
        super().close()
        self._batch.close()
