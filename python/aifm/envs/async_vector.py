"""Asynchronous vector environment in EnvPool's style: :meth:`~AifmAsyncVectorEnv.send`
hands some envs their actions and returns at once, :meth:`~AifmAsyncVectorEnv.recv` returns
the first ``batch_size`` envs that finished, identified by ``info["env_id"]``. With
``batch_size < num_envs`` the policy's forward pass for one group overlaps the stepping of the
others on the Rust worker threads (the GIL is released while they step)::

    import numpy as np
    from aifm.envs import AifmAsyncVectorEnv

    env = AifmAsyncVectorEnv("AIFM/Heading-v0", num_envs=64, batch_size=16, num_threads=2)
    env.async_reset(seed=0)               # every env resets; all 64 are in flight
    for _ in range(1000):
        obs, rew, terminated, truncated, info = env.recv()   # 16 envs, in finishing order
        env_id = info["env_id"]
        actions = policy(obs)                                # shape (16, 2)
        env.send(actions, env_id)
    env.close()

Each env's results are bit-identical to :class:`aifm.envs.AifmVectorEnv`'s env ``i`` (and to
a single :class:`aifm.AifmEnv` seeded ``seed + i``) for the same action sequence, whatever
the arrival order, ``batch_size`` or ``num_threads``. Autoreset as the sync vector env
(``NEXT_STEP``: the step after an episode's end resets the env, ignores its action and
returns reward 0 with ``info["was_reset"]``; ``SAME_STEP``: the final observation is in
``info["final_obs"]`` rows of envs with ``terminated | truncated``).

Protocol errors (:class:`aifm.AsyncOrderError`): ``send`` to an env whose last result has not
been received, ``recv`` with fewer than ``batch_size`` envs in flight, ``async_reset`` with envs
in flight. An unknown or repeated env id or a bad action is an :class:`aifm.ActionError`.
A refused call changes nothing.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from .. import _core
from .._errors import ActionError, ActionTypeError, AifmError, ConfigError
from .._validate import check_action_values, check_int
from ..config import build_overrides, to_json
from .registry import task_of, versioned
from .vector import MODE_NAMES, check_num_envs, check_num_threads, check_seeds, resolve_modes

__all__ = ["AifmAsyncVectorEnv"]


class AifmAsyncVectorEnv:
    """EnvPool-style asynchronous batch of :class:`aifm.AifmEnv` of one task, in Rust.

    Args:
        task: a task name or an env id (``"AIFM/Heading-v0"``).
        num_envs: number of environments, 1..=2**20.
        batch_size: envs per :meth:`recv`, 1..=``num_envs`` (None: ``num_envs``, which is
            synchronous stepping with extra steps).
        num_threads: worker threads (0: one per 32 free-flight or 128 tethered envs, at most
            one per core; always at least one worker, off the calling thread).
        autoreset_mode: Gymnasium's ``NEXT_STEP`` (default), ``SAME_STEP`` or ``DISABLED``.
        configs: optional per-env configuration dicts; ``**kwargs``: configuration of every
            env, as for :class:`aifm.AifmEnv`.
    """

    def __init__(
        self,
        task: str = "heading",
        num_envs: int = 1,
        batch_size: int | None = None,
        num_threads: int = 0,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        configs: list[dict[str, Any]] | None = None,
        **kwargs: Any,
    ) -> None:
        kwargs = versioned(task, kwargs, kwargs.get("config"))
        task = task_of(task)
        mode = resolve_modes(autoreset_mode, None)
        num_envs = check_num_envs(num_envs)
        batch = num_envs if batch_size is None else check_int("batch_size", batch_size, 1, num_envs)
        threads = check_num_threads(num_threads, num_envs)
        over = build_overrides(**kwargs)
        per_env = None
        if configs is not None:
            if not isinstance(configs, (list, tuple)) or len(configs) != num_envs:
                raise ConfigError(f"configs must be a list of {num_envs} dicts")
            per_env = [to_json(build_overrides(**{**kwargs, **c})) for c in configs]
        self._batch: Any = _core.AsyncBatchEnv(
            task, num_envs, batch, to_json(over), per_env, threads, MODE_NAMES[mode]
        )
        probe = _core.Env(task, to_json(over))
        fields = probe.obs_fields()
        self.task = task
        self.num_envs = num_envs
        self.batch_size = batch
        self.autoreset_mode = mode
        self.reward_terms: list[str] = list(probe.term_names())
        self.metric_names: list[str] = list(probe.metric_names())
        low = np.array([f["low"] for f in fields], dtype=np.float32)
        high = np.array([f["high"] for f in fields], dtype=np.float32)
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.closed = False

    @property
    def num_threads(self) -> int:
        """Worker threads stepping the envs."""
        return int(self._batch.num_threads)

    def _check_open(self) -> None:
        if self.closed:
            raise ConfigError(f"this {type(self).__name__} is closed: make a new one")

    def async_reset(self, seed: int | list[int | None] | None = None) -> None:
        """Reset every env (``seed``: None, an int ``s`` giving env ``i`` the stream of
        ``s + i``, or a list of N ints/Nones) and put all of them in flight: the next
        :meth:`recv` calls return their reset observations. Refused
        (:class:`aifm.AsyncOrderError`) while envs are in flight."""
        self._check_open()
        self._batch.async_reset(check_seeds(seed, self.num_envs))

    def send(self, actions: Any, env_id: Any) -> None:
        """Hand env ``env_id[k]`` the action ``actions[k]`` (shape (len(env_id), 2), finite)
        and return at once."""
        self._check_open()
        ids = np.asarray(env_id)
        if ids.ndim != 1 or ids.dtype.kind not in "iu":
            raise ActionError(f"env_id must be a 1-d integer array, got {ids.dtype} {ids.shape}")
        a = np.asarray(actions)
        if a.ndim == 0:
            raise ActionTypeError(f"actions must be an array of shape ({len(ids)}, 2)")
        if a.dtype.kind not in "fiu" or a.shape != (len(ids), 2):
            raise ActionError(
                f"actions {a.dtype} {a.shape} are not real numbers of shape ({len(ids)}, 2)"
            )
        check_action_values(a, lambda i: f"action of env_id {int(ids[i[0]])} (entry {i[1]})")
        self._batch.send(
            np.ascontiguousarray(a, dtype=np.float32),
            np.ascontiguousarray(ids, dtype=np.int64),
        )

    def recv(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Wait for the next ``batch_size`` envs to finish (in finishing order). Returns
        ``obs`` (b, obs_dim), ``rewards``, ``terminated``, ``truncated`` and an info dict of
        arrays over those b envs: ``env_id``, ``diverged``, ``was_reset``, ``reward_<term>``;
        where an episode ended ``is_success``, the task metrics and ``final_obs`` (rows of the
        other envs zero; ``_key`` masks as in Gymnasium's vector infos).

        If an env's job failed on its worker (a reset's error, or a panic while stepping,
        raised as :class:`aifm.ResetNeeded`; :meth:`send` refuses bad actions itself), raises
        that env's error after the whole batch is collected: ``err.env_id`` names the env and
        ``err.results`` holds this method's five return values for the batch, the failed
        env's row zero and the others valid; every env of the batch is idle again, so nothing
        is lost."""
        self._check_open()
        try:
            out = self._batch.recv()
        except AifmError as e:
            if hasattr(e, "results"):
                e.results = self._results(e.results)
            raise
        return self._results(out)

    def _results(
        self, out: dict[str, Any]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """The return values of :meth:`recv` from the core's dict."""
        info: dict[str, Any] = {
            "env_id": out["env_id"],
            "diverged": out["diverged"],
            "was_reset": out["was_reset"],
        }
        for k, name in enumerate(self.reward_terms):
            info[f"reward_{name}"] = out["terms"][:, k]
        done = out["done"]
        if done.any():
            info["final_obs"] = out["final_obs"]
            info["_final_obs"] = done.copy()
            info["is_success"] = np.where(done, out["is_success"], False)
            info["_is_success"] = done.copy()
            for k, name in enumerate(self.metric_names):
                info[name] = out["metrics"][:, k]
                info[f"_{name}"] = done.copy()
        return out["obs"], out["rewards"], out["terminated"], out["truncated"], info

    def step(
        self, actions: Any, env_id: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """:meth:`send` then :meth:`recv` (EnvPool's ``step(action, env_id)``)."""
        self.send(actions, env_id)
        return self.recv()

    def state(self, i: int) -> dict[str, Any]:
        """The true state of env ``i`` (see :meth:`aifm.AifmEnv.state`)."""
        self._check_open()
        return self._batch.state(check_int("env index i", i, 0, self.num_envs - 1))

    def close(self) -> None:
        """Stop the worker threads (after the envs in flight finish)."""
        if not self.closed:
            self._batch = None
            self.closed = True
