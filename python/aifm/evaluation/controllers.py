"""The controllers an evaluation drives (see :class:`aifm.evaluation.episodes.Controller`):

* :class:`BaselineController` — the task's comb-filtered PID (:class:`aifm.Baseline`), one
  instance per episode, reset at its start;
* :class:`PolicyController` — a stable-baselines3 model, deterministic actions, observations
  normalised with the run's saved ``VecNormalize`` statistics;
* :class:`aifm.evaluation.rllib.RLModuleController` — the policy of an ``aifm rllib`` run
  (needs Ray).

:func:`make_controller` builds one from ``"pid"`` or a run folder (:mod:`aifm.runs`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ConfigError
from .._extras import require_extra
from ..envs.baseline import Baseline
from ..envs.env import AifmEnv
from ..envs.registry import env_id_of
from ..runs import is_rllib_run, load_run
from .episodes import Controller, act_in_blocks

__all__ = [
    "BASELINE_NAMES",
    "BaselineController",
    "PolicyController",
    "act_in_blocks",
    "load_run",
    "make_controller",
]

BASELINE_NAMES = ("pid", "baseline")
"""The names that select the task's baseline controller (``--controller pid``)."""


class BaselineController:
    """The task's classical baseline (:class:`aifm.Baseline`, comb-filtered PID) as a batch
    controller: one controller per episode, each reset when its episode starts."""

    def __init__(self, env_id: str, env_kwargs: dict[str, Any] | None = None) -> None:
        self.name = "pid"
        self._proto = AifmEnv(env_id_of(env_id), **dict(env_kwargs or {}))
        self._ctl: list[Any] = []

    def start(self, n: int) -> None:
        self._ctl = [Baseline(self._proto) for _ in range(n)]
        for c in self._ctl:
            c.reset()

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.stack([c.act(o) for c, o in zip(self._ctl, obs, strict=True)])


class PolicyController:
    """A stable-baselines3 model acting deterministically.

    Args:
        model: the SB3 algorithm (``PPO``, ``SAC``...).
        obs_rms: ``(mean, var)`` of the observation normalisation, or None.
        clip_obs: clip of normalised observations (``VecNormalize.clip_obs``).
        epsilon: ``VecNormalize.epsilon``.
        name: label in reports.
    """

    def __init__(
        self,
        model: Any,
        obs_rms: tuple[np.ndarray, np.ndarray] | None = None,
        clip_obs: float = 10.0,
        epsilon: float = 1e-8,
        name: str = "policy",
    ) -> None:
        self.model = model
        self.obs_rms = obs_rms
        self.clip_obs = float(clip_obs)
        self.epsilon = float(epsilon)
        self.name = name

    @classmethod
    def from_vecnormalize(cls, model: Any, vecnorm: Any, name: str = "policy") -> PolicyController:
        """Take the normalisation of a ``VecNormalize`` (None: no normalisation). The
        statistics are copied, so later training does not change this controller."""
        if vecnorm is None or not getattr(vecnorm, "norm_obs", False):
            return cls(model, None, name=name)
        rms = (np.array(vecnorm.obs_rms.mean), np.array(vecnorm.obs_rms.var))
        return cls(model, rms, vecnorm.clip_obs, vecnorm.epsilon, name=name)

    def start(self, n: int) -> None:
        return None

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return obs
        mean, var = self.obs_rms
        z = (obs - mean) / np.sqrt(var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions, computed in blocks (:func:`act_in_blocks`)."""
        return act_in_blocks(
            lambda x: self.model.predict(x, deterministic=True)[0], self.normalize(obs)
        )


def make_controller(
    spec: str | Path,
    env_id: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
    model: str = "best",
) -> tuple[Controller, str, dict[str, Any], dict[str, Any]]:
    """A controller from ``"pid"`` (needs ``env_id``) or a run folder. Returns the controller,
    the env id, its env kwargs and a description (model path, algo...)."""
    s = str(spec)
    ctl: Controller
    if s.lower() in BASELINE_NAMES:
        if env_id is None:
            raise ConfigError("--controller pid needs --env (e.g. --env AIFM/Heading-v0)")
        ctl = BaselineController(env_id, env_kwargs)
        return ctl, env_id, dict(env_kwargs or {}), {"controller": "pid"}
    if s.endswith(".onnx"):  # a policy written by `aifm export --format onnx`
        from ..export.onnx import OnnxController

        octl = OnnxController(s)
        if env_id is not None and env_id != octl.env_id:
            raise ConfigError(f"{s} is a policy for {octl.env_id}, not {env_id}")
        kw = {**octl.env_kwargs, **dict(env_kwargs or {})}
        return octl, octl.env_id, kw, {"controller": octl.name, "onnx": s}
    if not Path(s).is_dir():
        raise ConfigError(
            f"controller {s!r} is neither 'pid', an .onnx file nor a run folder "
            f"({s} does not exist)"
        )
    if is_rllib_run(s):
        require_extra("ray", f"aifm evaluate of the RLlib run {s}")  # Ray and torch
        from .rllib import load_controller

        ctl, cfg = load_controller(s)
        kw = dict(cfg.get("env_config") or {})
        desc = {"controller": ctl.name, "run": s, "model": "rllib checkpoint"}
    else:
        require_extra("sb3", f"aifm evaluate of the stable-baselines3 run {s}")
        cfg, mdl, vecnorm = load_run(s, model)
        kw = dict(cfg.get("hyperparams", {}).get("env_kwargs") or {})
        ctl = PolicyController.from_vecnormalize(mdl, vecnorm, name=cfg["algo"])
        desc = {"controller": cfg["algo"], "run": s, "model": cfg["_model_path"]}
    run_env = cfg["env_id"]
    if env_id is not None and env_id != run_env:
        raise ConfigError(f"run {s} was trained on {run_env}, not {env_id}")
    if env_kwargs:
        kw.update(env_kwargs)
    return ctl, run_env, kw, desc
