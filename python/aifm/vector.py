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
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core
from ._errors import ActionError, ConfigError
from .env import TASKS, build_overrides, to_json

__all__ = ["AifmVectorEnv", "check_actions", "describe", "resolve_modes"]

_MODES = {
    AutoresetMode.NEXT_STEP: "next_step",
    AutoresetMode.SAME_STEP: "same_step",
    AutoresetMode.DISABLED: "disabled",
}


def _seeds(seed: int | list[int | None] | None, n: int) -> list[int | None]:
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        if seed < 0:
            raise ConfigError(f"seed = {seed} must be a non-negative integer")
        return [int(seed) + i for i in range(n)]
    if isinstance(seed, (list, tuple)):
        if len(seed) != n:
            raise ConfigError(f"seed list has {len(seed)} entries, expected num_envs = {n}")
        out: list[int | None] = []
        for i, s in enumerate(seed):
            if s is not None and (
                isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0
            ):
                raise ConfigError(f"seed[{i}] = {s!r} must be a non-negative integer or None")
            out.append(None if s is None else int(s))
        return out
    raise ConfigError(f"seed must be an int, a list of ints or None, got {type(seed).__name__}")


def check_actions(actions: Any, n: int) -> np.ndarray:
    """Validate a batch of actions: numeric, shape (n, 2), finite. Returns float32, C order."""
    a = np.asarray(actions)
    if a.dtype.kind not in "fiu":
        raise ActionError(f"actions dtype {a.dtype} is not a real number type")
    if a.shape != (n, 2):
        raise ActionError(f"actions shape {a.shape} is not ({n}, 2)")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise ActionError(f"action of env {bad[0]} (entry {bad[1]}) is not finite")
    return np.ascontiguousarray(a, dtype=np.float32)


def resolve_modes(autoreset_mode: AutoresetMode | str, render_mode: str | None) -> AutoresetMode:
    """Check ``render_mode`` and return ``autoreset_mode`` as an ``AutoresetMode`` (strings:
    Gymnasium's values or the core's names ``next_step``/``same_step``/``disabled``)."""
    if isinstance(autoreset_mode, str):
        by_name = {v: k for k, v in _MODES.items()}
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
        task: ``"tethered"``, ``"cruise"`` or ``"heading"``.
        num_envs: number of environments.
        num_threads: worker threads (0 = all cores).
        autoreset_mode: Gymnasium's ``NEXT_STEP`` (default), ``SAME_STEP`` or ``DISABLED``.
        configs: optional list of per-env configuration dicts (same keys as the kwargs).
        **kwargs: configuration of every env, as for :class:`aifm.AifmEnv`.

    Infos are dicts of arrays with ``_key`` masks: ``reward_<term>`` and ``diverged`` for the
    envs that stepped; ``is_success`` and the task metrics for envs whose episode ended
    (``SAME_STEP``: inside ``final_info``, with ``final_obs``, like ``SyncVectorEnv``).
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
        if task not in TASKS:
            raise ConfigError(f"unknown task {task!r}: expected one of {', '.join(TASKS)}")
        autoreset_mode = resolve_modes(autoreset_mode, render_mode)
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ConfigError(f"num_envs = {num_envs!r} must be a positive integer")
        over = build_overrides(**kwargs)
        per_env = None
        if configs is not None:
            if len(configs) != num_envs:
                raise ConfigError(f"configs has {len(configs)} entries, expected {num_envs}")
            per_env = [to_json(build_overrides(**{**kwargs, **c})) for c in configs]
        self._batch = _core.BatchEnv(
            task, num_envs, to_json(over), per_env, num_threads, _MODES[autoreset_mode]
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
        return self._batch.num_threads

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all envs, or those in ``options["reset_mask"]`` (bool array of length N)."""
        seeds = _seeds(seed, self.num_envs)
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
        return obs, {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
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
            keep = ~done
            for key, val in step_info.items():
                infos[key] = val
                if key.startswith("_"):
                    infos[key] = val & keep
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
        else:
            infos = step_info
        return out["obs"], out["rewards"], out["terminated"], out["truncated"], infos

    def state(self, i: int) -> dict[str, Any]:
        """The true state of env ``i`` (see :meth:`aifm.AifmEnv.state`)."""
        return self._batch.state(int(i))

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode='rgb_array'")
            return None
        from .render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.task)
        return tuple(self._renderer.draw(self.state(i), []) for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        self._renderer = None
