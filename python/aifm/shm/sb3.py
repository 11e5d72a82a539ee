"""The stable-baselines3 ``VecEnv`` over shared-memory servers (needs stable-baselines3:
``pip install 'aifm[sb3]'``); ``aifm.shm.ShmVecEnv`` loads this module on first use."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields
from typing import Any

from .._errors import ConfigError
from ..config import build_overrides
from ..envs.env import AifmEnv
from ..envs.registry import task_of
from ..sb3 import AifmVecEnv
from .vector import ShmOptions, _open

__all__ = ["ShmVecEnv"]

#: The options ``**shm_kwargs`` may set (``copy`` is always on: SB3 keeps observations).
_OPTION_NAMES = {f.name for f in fields(ShmOptions)} - {"copy"}


class ShmVecEnv(AifmVecEnv):
    """SB3 ``VecEnv`` over shared-memory servers (the semantics of
    :class:`aifm.sb3.AifmVecEnv`; observations are always copies).

    Args:
        env: env id or task name.
        n_envs: number of envs.
        workers, shards_per_worker, num_threads: as for :class:`ShmVectorEnv`.
        seed: env ``i`` is seeded with ``seed + i`` at the first reset.
        env_kwargs: configuration, as for :class:`aifm.AifmEnv`.
        render_mode: None or ``"rgb_array"``.
        run_id, shards: attach to running servers (see :class:`ShmVectorEnv`).
        **shm_kwargs: ``wait``, ``spin_us``, ``timeout``, ``step_timeout``,
            ``connect_timeout``, ``server_wait``, ``server_spin_us``.
    """

    def __init__(
        self,
        env: str = "AIFM/Heading-v0",
        n_envs: int = 1,
        workers: int = 1,
        shards_per_worker: int = 1,
        num_threads: int | None = None,
        seed: int | None = None,
        env_kwargs: dict[str, Any] | None = None,
        render_mode: str | None = None,
        run_id: str | None = None,
        shards: list[int] | None = None,
        **shm_kwargs: Any,
    ) -> None:
        task = task_of(env)
        kwargs = dict(env_kwargs or {})
        unknown = set(shm_kwargs) - _OPTION_NAMES
        if unknown:
            raise ConfigError(f"unknown option(s) {sorted(unknown)}")
        opts = ShmOptions(**shm_kwargs, copy=True)
        self._proto = AifmEnv(task, render_mode=render_mode, **kwargs)
        over = build_overrides(**kwargs)
        self._batch, self._run_id = _open(
            task,
            n_envs,
            workers=workers,
            shards_per_worker=shards_per_worker,
            num_threads=num_threads,
            mode="same_step",
            over=over,
            per_env=None,
            run_id=run_id,
            shards=shards,
            opts=opts,
        )
        self._adopt(task, n_envs, render_mode, seed)

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Env ``i`` gets ``seed + i`` (``i`` its global index in the run) at the next
        ``reset()``."""
        off = self._batch.env_offset
        if seed is None:
            self._seeds = [None] * self.num_envs
        else:
            self._seeds = [int(seed) + off + i for i in range(self.num_envs)]
        return list(self._seeds)

    @property
    def run_id(self) -> str:
        return self._run_id

    @property
    def server_pids(self) -> list[int]:
        return self._batch.launcher.pids if self._batch.launcher is not None else []

    def close(self) -> None:
        self._renderer = None
        self._batch.close()
