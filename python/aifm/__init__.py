"""aifm: a deterministic flapping-wing micro air vehicle simulator for reinforcement learning.

``import aifm`` registers the Gymnasium environments ``AIFM/Tethered-v0``, ``AIFM/Cruise-v0``
and ``AIFM/Heading-v0``; ``gymnasium.make("aifm:AIFM/Heading-v0")`` works without the import.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from . import _core
from ._errors import ActionError, AifmError, ConfigError, ResetNeeded, TrimError
from .envs.env import ENV_IDS, TASKS, AifmEnv, task_of

__version__ = "0.1.0"

__all__ = [
    "AifmEnv",
    "AifmError",
    "ActionError",
    "ConfigError",
    "ResetNeeded",
    "TrimError",
    "ENV_IDS",
    "TASKS",
    "default_config",
    "register_envs",
    "Baseline",
    "checkout_source_hash",
]


def default_config(task: str) -> dict[str, Any]:
    """The full default configuration of a task (every key :class:`AifmEnv` accepts);
    ``task`` is a task name (``"heading"``) or an env id (``"AIFM/Heading-v0"``)."""
    return json.loads(_core.default_config_json(task_of(task)))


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
        self.obs_dim: int = int(base.observation_space.shape[0])
        self._ctl = _core.Baseline(base.task, trim, base._core.control_dt, self.obs_dim)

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


def register_envs() -> None:
    """Register the environments with Gymnasium (idempotent).

    The registered ``max_episode_steps`` is the core's default time limit, and the registered
    additional wrapper :class:`aifm.wrappers.SyncTimeLimit` keeps the core's limit equal to
    Gymnasium's ``TimeLimit``: ``gymnasium.make(id, max_episode_steps=N)`` and
    ``gymnasium.make(id, config={"max_episode_steps": N})`` end episodes at the same step,
    with ``is_success`` and the metrics in the last ``info``. ``gymnasium.make_vec`` still
    returns the native :class:`aifm.vector.AifmVectorEnv` (which takes ``max_episode_steps``
    itself)."""
    import gymnasium

    from .envs.wrappers import registered_wrappers

    for task, env_id in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        limit = json.loads(_core.default_config_json(task))["max_episode_steps"]
        gymnasium.register(
            id=env_id,
            entry_point="aifm.envs.env:AifmEnv",
            kwargs={"task": task},
            max_episode_steps=limit,
            additional_wrappers=registered_wrappers(limit),
            vector_entry_point="aifm.envs.vector:AifmVectorEnv",
        )


# ------------------------------------------------------------------ stale build detection
#: Source folders hashed into ``_core.built_source_hash()`` (``bindings/python/build.rs``).
_SOURCE_DIRS = ("env-core/src", "bindings/shm/src", "bindings/python/src")


def _source_files(root: Path) -> list[tuple[str, Path]]:
    out: list[tuple[str, Path]] = []
    for d in _SOURCE_DIRS:
        for dirpath, _dirs, files in os.walk(root / d):
            for f in files:
                p = Path(dirpath) / f
                if p.is_file():
                    out.append((p.relative_to(root).as_posix(), p))
    out.sort(key=lambda t: t[0].encode())
    return out


def checkout_source_hash(root: str | Path) -> str:
    """SHA-256 of the Rust sources of the extension in the checkout at ``root``, computed as
    ``bindings/python/build.rs`` does at build time (compare with
    ``aifm._core.built_source_hash()``)."""
    h = hashlib.sha256()
    for rel, p in _source_files(Path(root)):
        data = p.read_bytes()
        h.update(rel.encode() + b"\0" + f"{len(data)}\n".encode())
        h.update(data)
    return h.hexdigest()


def _stale_build(root: Path, built_hash: str | None, built_mtime: float) -> bool:
    """Whether the extension built at ``built_mtime`` with ``built_hash`` is older than the
    Rust sources at ``root``. Cheap when it is current: files are hashed only if one of them
    changed after the build."""
    files = _source_files(root)
    if not files:
        return False
    if built_hash is None:  # built before the hash was embedded
        return True
    if all(p.stat().st_mtime <= built_mtime for _, p in files):
        return False
    return checkout_source_hash(root) != built_hash


def _warn_if_stale() -> None:
    """Warn once, at import, when running from a source checkout whose Rust sources differ
    from those the loaded ``_core`` was built from (edited without ``make develop``)."""
    root = Path(__file__).resolve().parent.parent.parent
    so = getattr(_core, "__file__", None)
    if not (root / "env-core").is_dir() or not (root / "python").is_dir() or so is None:
        return
    try:
        built = getattr(_core, "built_source_hash", None)
        stale = _stale_build(root, built() if built else None, os.stat(so).st_mtime)
    except OSError:
        return
    if stale:
        warnings.warn(
            "the compiled aifm core is older than the Rust sources in this checkout: run "
            "`make develop`",
            RuntimeWarning,
            stacklevel=3,
        )


_warn_if_stale()


register_envs()
