"""Native vector environment: N environments in one Rust batch, stepped on a thread pool.

``gymnasium.make_vec("AIFM/Heading-v0", num_envs=N)`` returns :class:`AifmVectorEnv` (the
registered ``vector_entry_point``). Seeds: ``reset(seed=s)`` gives env ``i`` the stream of
``s + i``; a list gives per-env seeds. Env ``i``'s results are bit-identical to a single
:class:`aifm.AifmEnv` reset with that seed and fed the same actions, whatever ``num_envs`` or
``num_threads``.

Buffer ownership: every array returned by :meth:`~AifmVectorEnv.reset` and
:meth:`~AifmVectorEnv.step` is a fresh copy owned by the caller; the Rust batch writes into its
own buffers with the GIL released and never touches returned arrays again (stable-baselines3
keeps references to observations).
"""

from __future__ import annotations

import json
import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import _core
from .._errors import ActionError, ConfigError
from .._validate import SEED_MAX, check_action_values, check_int
from ..config import build_overrides, to_json
from ..viz.renderer import Renderer
from .registry import task_of

__all__ = [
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

#: Largest batch the core builds.
MAX_ENVS = 1 << 20

#: The core's names of Gymnasium's autoreset modes.
MODE_NAMES = {
    AutoresetMode.NEXT_STEP: "next_step",
    AutoresetMode.SAME_STEP: "same_step",
    AutoresetMode.DISABLED: "disabled",
}


def max_threads() -> int:
    """The largest ``num_threads`` accepted: 4 × ``os.cpu_count()``, at most 1024 (more
    threads than that is a typo, not a configuration)."""
    return min(1024, 4 * (os.cpu_count() or 1))


def check_num_envs(num_envs: Any, name: str = "num_envs") -> int:
    """``num_envs`` as an int in 1..=2**20 (numpy integers accepted), else ConfigError."""
    return check_int(name, num_envs, 1, MAX_ENVS)


def check_num_threads(num_threads: Any, num_envs: int) -> int:
    """``num_threads`` checked (an integer in 0..=:func:`max_threads`) and capped at
    ``num_envs``: a thread beyond one per env would have nothing to step. 0 stays 0: the core
    then chooses one thread per 32 free-flight or 128 tethered envs (about 0.2 ms of stepping
    each; fewer envs per thread cost more in hand-offs than they save), at most one per
    core."""
    n = check_int("num_threads", num_threads, 0, max_threads())
    return min(n, num_envs)


def check_seeds(seed: Any, n: int) -> list[int | None]:
    """Per-env seeds of ``reset(seed=...)``: None, an int ``s`` (env ``i`` gets ``s + i``; all
    in 0..=2**64-1) or a list of ``n`` ints or Nones."""
    if seed is None:
        return [None] * n
    if isinstance(seed, (list, tuple)):
        if len(seed) != n:
            raise ConfigError(f"seed list has {len(seed)} entries, expected num_envs = {n}")
        return [
            None if s is None else check_int(f"seed[{i}]", s, 0, SEED_MAX)
            for i, s in enumerate(seed)
        ]
    s = check_int("seed", seed, 0, SEED_MAX - (n - 1))
    return [s + i for i in range(n)]


def check_actions(actions: Any, n: int) -> np.ndarray:
    """Validate a batch of actions: numeric, shape (n, 2), finite. Returns float32, C order."""
    a = np.asarray(actions)
    if a.dtype.kind not in "fiu":
        raise ActionError(f"actions dtype {a.dtype} is not a real number type")
    if a.shape != (n, 2):
        raise ActionError(f"actions shape {a.shape} is not ({n}, 2)")
    check_action_values(a, lambda i: f"action of env {i[0]} (entry {i[1]})")
    return np.ascontiguousarray(a, dtype=np.float32)


def resolve_modes(autoreset_mode: AutoresetMode | str, render_mode: str | None) -> AutoresetMode:
    """Check ``render_mode`` and return ``autoreset_mode`` as an ``AutoresetMode`` (strings:
    Gymnasium's values or the core's names ``next_step``/``same_step``/``disabled``)."""
    if isinstance(autoreset_mode, str):
        by_name = {v: k for k, v in MODE_NAMES.items()}
        try:
            autoreset_mode = by_name.get(autoreset_mode) or AutoresetMode(autoreset_mode)
        except ValueError as e:
            raise ConfigError(f"autoreset_mode {autoreset_mode!r} is not valid") from e
    if render_mode not in (None, "rgb_array"):
        raise ConfigError(f"render_mode={render_mode!r}: expected None or 'rgb_array'")
    return autoreset_mode


def describe(task: str, config_json: str) -> dict[str, Any]:
    """What a vector env needs to know of its envs, from one probe env of the configuration
    (also validates it, with aifm's errors): task, observation fields, reward-term and metric
    names, resolved configuration and trim (None for the tethered task)."""
    probe = _core.Env(task, config_json)
    trim = probe.trim_json()
    return {
        "task": task,
        "obs_fields": probe.obs_fields(),
        "term_names": probe.term_names(),
        "metric_names": probe.metric_names(),
        "config": json.loads(probe.config_json()),
        "trim": json.loads(trim) if trim else None,
    }


class AifmVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """A batch of :class:`aifm.AifmEnv` of one task, in Rust.

    Args:
        task: a task name (``"tethered"``, ``"cruise"``, ``"heading"``) or an env id
            (``"AIFM/Heading-v0"``).
        num_envs: number of environments, 1..=2**20 (numpy integers accepted).
        num_threads: worker threads, 0..=4 × ``os.cpu_count()``, capped at ``num_envs`` (a
            thread per env is the most that can be busy); 0 (default): one per 32 free-flight
            or 128 tethered envs, at most one per core (see :func:`check_num_threads`).
            Results do not depend on it.
        autoreset_mode: Gymnasium's ``NEXT_STEP`` (default), ``SAME_STEP`` or ``DISABLED``.
        configs: optional list of per-env configuration dicts (same keys as the kwargs).
        **kwargs: configuration of every env, as for :class:`aifm.AifmEnv`.

    Infos follow ``gymnasium.vector.SyncVectorEnv`` over :class:`aifm.AifmEnv` (dicts of
    arrays with ``_key`` masks):

    * ``reset``: the task targets ``target_*`` (float64, absolute, see
      :meth:`aifm.AifmEnv.reset`) of the envs reset.
    * ``step``: ``reward_<term>`` and ``diverged`` for the envs that stepped; ``is_success``
      and the task metrics for envs whose episode ended; the ``target_*`` of the envs
      reset in this step (``NEXT_STEP``: the envs that finished at the previous step;
      ``SAME_STEP``: the envs that finished now, whose step info is in ``final_info``, with
      ``final_obs``, as in ``SyncVectorEnv``).

    Value arrays of keys absent for some envs hold zeros there (``SyncVectorEnv``'s
    convention); check the ``_key`` mask. Every transport gives the same infos, bit for bit:
    :class:`aifm.ray.RayVectorEnv` and :class:`aifm.shm.ShmVectorEnv` included.

    After :meth:`close`, ``reset`` and ``step`` raise :class:`aifm.ConfigError`.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}

    def __init__(
        self,
        task: str = "heading",
        num_envs: int = 1,
        num_threads: int = 0,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        configs: list[dict[str, Any]] | None = None,
        **kwargs: Any,
    ) -> None:
        self.closed = True  # until fully open (gymnasium's __del__ checks it)
        task = task_of(task)
        autoreset_mode = resolve_modes(autoreset_mode, render_mode)
        num_envs = check_num_envs(num_envs)
        num_threads = check_num_threads(num_threads, num_envs)
        over = build_overrides(**kwargs)
        per_env = None
        if configs is not None:
            if not isinstance(configs, (list, tuple)):
                raise ConfigError(f"configs must be a list of dicts, got {type(configs).__name__}")
            if len(configs) != num_envs:
                raise ConfigError(f"configs has {len(configs)} entries, expected {num_envs}")
            per_env = [to_json(build_overrides(**{**kwargs, **c})) for c in configs]
        self._batch = _core.BatchEnv(
            task, num_envs, to_json(over), per_env, num_threads, MODE_NAMES[autoreset_mode]
        )
        self._adopt(describe(task, to_json(over)), num_envs, autoreset_mode, render_mode, kwargs)

    def _adopt(
        self,
        info: dict[str, Any],
        num_envs: int,
        autoreset_mode: AutoresetMode,
        render_mode: str | None,
        kwargs: dict[str, Any],
    ) -> None:
        """Set the attributes from a batch's description (:func:`describe`; the shm servers
        send the same keys): ``task``, ``obs_fields``, ``term_names``, ``metric_names``,
        ``config``, ``trim``."""
        fields = info["obs_fields"]
        self._kwargs = dict(kwargs)
        self.obs_fields = fields
        self.task = info["task"]
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, autoreset_mode=autoreset_mode)
        self.reward_terms = list(info["term_names"])
        self.metric_names = list(info["metric_names"])
        self.config = info["config"]
        self.trim = info["trim"]
        low = np.array([f["low"] for f in fields], dtype=np.float32)
        high = np.array([f["high"] for f in fields], dtype=np.float32)
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._mode = autoreset_mode
        self._renderer = None
        self.closed = False

    @property
    def num_threads(self) -> int:
        """Threads stepping the batch: the ``num_threads`` asked for, at most ``num_envs``; for
        0 the count the core chose (one per 32 free-flight or 128 tethered envs, at most one
        per core). ``ShmVectorEnv``: the total over the attached shards; ``RayVectorEnv``: the
        first actor's."""
        return self._batch.num_threads

    def _check_open(self) -> None:
        if self.closed:
            raise ConfigError(f"this {type(self).__name__} is closed: make a new one")

    def _target_info(self, infos: dict[str, Any], envs: np.ndarray) -> None:
        """Add the ``target_*`` of the envs in the bool mask ``envs`` (SyncVectorEnv layout)."""
        if not envs.any():
            return
        for key, values in self._batch.targets().items():
            infos[key] = np.where(envs, values, 0.0)
            infos[f"_{key}"] = envs.copy()

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all envs, or those in ``options["reset_mask"]`` (bool array of length N).
        ``seed``: None, an int ``s`` (env ``i`` gets ``s + i``) or a list of N ints/Nones,
        all in 0..=2**64-1. Returns the observations (N, obs_dim) and the reset infos (the
        ``target_*`` of the envs reset)."""
        self._check_open()
        seeds = check_seeds(seed, self.num_envs)
        mask = None
        opts = dict(options or {})
        if "reset_mask" in opts:
            mask = np.asarray(opts.pop("reset_mask"))
            if mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
                raise ConfigError(
                    f"reset_mask must be a bool array of shape ({self.num_envs},), "
                    f"got {mask.dtype} {mask.shape}"
                )
        if opts:
            raise ConfigError(f"unknown reset option(s) {sorted(opts)}: expected ['reset_mask']")
        obs = self._batch.reset(seeds, mask)
        infos: dict[str, Any] = {}
        self._target_info(infos, np.ones(self.num_envs, dtype=bool) if mask is None else mask)
        return obs, infos

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        self._check_open()
        a = check_actions(actions, self.num_envs)
        out = self._batch.step(a)
        stepped = ~out["was_reset"]
        infos: dict[str, Any] = {}
        step_info: dict[str, Any] = {}
        for k, name in enumerate(self.reward_terms):
            step_info[f"reward_{name}"] = out["terms"][:, k]
            step_info[f"_reward_{name}"] = stepped
        step_info["diverged"] = out["diverged"]
        step_info["_diverged"] = stepped
        done = out["done"]
        if done.any():
            step_info["is_success"] = out["is_success"]
            step_info["_is_success"] = done
            for k, name in enumerate(self.metric_names):
                step_info[name] = out["metrics"][:, k]
                step_info[f"_{name}"] = done
        if self._mode == AutoresetMode.SAME_STEP:
            # as SyncVectorEnv: a finished env's step info goes to final_info only, and a key
            # is present only if some env has it
            keep = ~done
            if keep.any():
                for name in self.reward_terms:
                    infos[f"reward_{name}"] = step_info[f"reward_{name}"]
                    infos[f"_reward_{name}"] = keep
                infos["diverged"] = step_info["diverged"]
                infos["_diverged"] = keep
            if done.any():
                final_obs = np.full(self.num_envs, None, dtype=object)
                for i in np.flatnonzero(done):
                    final_obs[i] = out["final_obs"][i]
                infos["final_obs"] = final_obs
                infos["_final_obs"] = done.copy()
                infos["final_info"] = {
                    k: (v & done if k.startswith("_") else v) for k, v in step_info.items()
                }
                infos["_final_info"] = done.copy()
                self._target_info(infos, done)  # the envs reset within this step
        else:
            infos = step_info if stepped.any() else {}
            if self._mode == AutoresetMode.NEXT_STEP and not stepped.all():
                self._target_info(infos, ~stepped)
        return out["obs"], out["rewards"], out["terminated"], out["truncated"], infos

    def state(self, i: int) -> dict[str, Any]:
        """The true state of env ``i`` in 0..num_envs-1 (see :meth:`aifm.AifmEnv.state`)."""
        return self._batch.state(check_int("env index i", i, 0, self.num_envs - 1))

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode='rgb_array'")
            return None
        if self._renderer is None:
            self._renderer = Renderer(self.task)
        return tuple(self._renderer.draw(self.state(i), []) for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        self._renderer = None
