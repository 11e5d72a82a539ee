"""The task's classical baseline controller (comb-filtered PID in the core), used like a
policy on one :class:`aifm.AifmEnv`."""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import _core
from .._errors import ConfigError
from .env import AifmEnv

__all__ = ["Baseline"]


class Baseline:
    """The task's classical baseline controller (comb-filtered PID), used like a policy:
    ``action = Baseline(env).act(obs)``. Call :meth:`reset` at every episode start.

    ``env`` is one :class:`AifmEnv` (or a Gymnasium wrapper of one). The controller has
    per-episode state, so it drives one env: for a vector env make one ``Baseline`` per env
    from single envs of the same configuration. Errors are :class:`ConfigError`.
    """

    def __init__(self, env: Any) -> None:
        base = getattr(env, "unwrapped", env)
        if not isinstance(base, AifmEnv):
            raise ConfigError(
                f"Baseline(env) needs a single aifm.AifmEnv (or a wrapper of one), got "
                f"{type(env).__name__}: the controller keeps per-episode state, so make one "
                "Baseline per env of a vector env"
            )
        trim = base.trim["throttle"] if base.trim else 0.55
        shape = base.observation_space.shape
        assert shape is not None  # a Box
        self.obs_dim: int = int(shape[0])
        self._ctl = _core.Baseline(base.task, trim, base.control_dt, self.obs_dim)

    def reset(self) -> None:
        """Forget the controller state (call at every episode start)."""
        self._ctl.reset()

    def act(self, obs: Any) -> np.ndarray:
        """The action (shape (2,), float32) for one observation of shape ``(obs_dim,)``."""
        o = np.asarray(obs)
        if o.dtype.kind not in "fiu":
            raise ConfigError(f"observation dtype {o.dtype} is not a real number type")
        if o.shape != (self.obs_dim,):
            raise ConfigError(
                f"observation shape {o.shape} is not ({self.obs_dim},): Baseline.act takes one "
                "observation of this task (a batch needs one Baseline per env)"
            )
        a = self._ctl.act(np.ascontiguousarray(o, dtype=np.float32))
        return np.array(a, dtype=np.float32)
