"""Wrappers registered with the environments."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import WrapperSpec

__all__ = ["SyncTimeLimit", "registered_wrappers"]


class SyncTimeLimit(
    gym.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray], gym.utils.RecordConstructorArgs
):
    """Keep the core's episode length equal to the ``TimeLimit`` below it.

    ``gymnasium.make(id, max_episode_steps=N)`` consumes ``N`` for its own ``TimeLimit``
    wrapper, so the environment never sees it. The aifm ids register this wrapper as an
    additional wrapper, which ``gymnasium.make`` applies outside ``TimeLimit``
    (``SyncTimeLimit<TimeLimit<OrderEnforcing<PassiveEnvChecker<AifmEnv>>>>``). At
    construction it reconciles the two limits, so the core truncates at the same step and
    that step's ``info`` carries ``is_success`` and the metrics:

    * ``TimeLimit``'s limit differs from ``registered_max_episode_steps`` (the registered
      default): it was asked for with ``make(..., max_episode_steps=N)``, and the core is set
      to ``N`` (:meth:`aifm.AifmEnv.set_time_limit`);
    * it equals the default: the core's configured limit wins (e.g. from
      ``config={"max_episode_steps": M}``) and ``TimeLimit`` is set to it, so ``env.spec``
      reports the limit the episodes really have.

    Without a ``TimeLimit`` (``make(..., max_episode_steps=-1)``) the core's own limit
    applies. The wrapper changes nothing else: ``reset`` and ``step`` pass through.

    Args:
        env: the environment, a ``TimeLimit`` somewhere above an :class:`aifm.AifmEnv`.
        registered_max_episode_steps: the ``max_episode_steps`` of the registered spec
            (None: always pass ``TimeLimit``'s limit to the core).
    """

    def __init__(
        self, env: gym.Env[np.ndarray, np.ndarray], registered_max_episode_steps: int | None = None
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, registered_max_episode_steps=registered_max_episode_steps
        )
        gym.Wrapper.__init__(self, env)
        self._sync(registered_max_episode_steps)

    def _sync(self, default: int | None) -> None:
        chain: list[gym.Wrapper[Any, Any, Any, Any]] = []
        e: Any = self.env
        limit: gym.wrappers.TimeLimit[Any, Any] | None = None
        while isinstance(e, gym.Wrapper):
            chain.append(e)
            if isinstance(e, gym.wrappers.TimeLimit):
                limit = e
                break
            e = e.env
        base = self.env.unwrapped
        setter = getattr(base, "set_time_limit", None)
        core = getattr(getattr(base, "_core", None), "max_episode_steps", None)
        if limit is None or setter is None or core is None:
            return
        n = int(limit._max_episode_steps)
        if default is None or n != default:
            setter(n)
        elif core != n:
            limit._max_episode_steps = int(core)
            for w in [self, *chain]:  # the specs cached so far carried the old limit
                w._cached_spec = None


class _VectorSafeWrappers(tuple):  # type: ignore[type-arg]
    """The registered ``additional_wrappers``: a tuple of :class:`WrapperSpec` whose ``len()``
    is 0, so that ``gymnasium.make_vec`` still takes the native ``vector_entry_point`` (it
    refuses specs with additional wrappers; :class:`aifm.envs.vector.AifmVectorEnv` handles
    ``max_episode_steps`` itself), while ``gymnasium.make`` — which iterates and slices the
    tuple — applies them. Truthiness, iteration, indexing and equality are a tuple's."""

    __slots__ = ()

    def __len__(self) -> int:
        return 0

    def __bool__(self) -> bool:
        return tuple.__len__(self) > 0

    def __repr__(self) -> str:
        return repr(tuple(iter(self)))


def registered_wrappers(max_episode_steps: int) -> tuple[WrapperSpec, ...]:
    """The ``additional_wrappers`` of an aifm spec registered with ``max_episode_steps``."""
    spec = WrapperSpec(
        name="SyncTimeLimit",
        entry_point="aifm.envs.wrappers:SyncTimeLimit",
        kwargs={"registered_max_episode_steps": int(max_episode_steps)},
    )
    return _VectorSafeWrappers((spec,))
