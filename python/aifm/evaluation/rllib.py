"""The policy of an ``aifm rllib`` run as an evaluation controller (needs Ray and torch:
``pip install 'aifm[ray]'``; :func:`aifm.evaluation.controllers.make_controller` loads this
module only for RLlib runs)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from ray.rllib.core.rl_module.rl_module import RLModule
from ray.rllib.utils.numpy import SMALL_NUMBER

from ..runs import RLLIB_MODULE_DIR, read_yaml, rllib_run_files
from .episodes import POLICY_BLOCK

__all__ = ["RLModuleController", "load_controller"]


class RLModuleController:
    """An RLlib ``RLModule`` as an evaluation controller (see :mod:`aifm.evaluation.episodes`):
    observations normalised like RLlib's ``MeanStdFilter`` with frozen ``obs_stats``
    ``(mean, std, clip)`` if given, deterministic actions (the action distribution's
    deterministic sample, clipped to [-1, 1]; RLlib's env runner unsquashes to the bounds,
    the same map for these bounds up to rounding), in fixed blocks of rows on the calling
    thread like :class:`aifm.evaluation.controllers.PolicyController`, so episodes do not
    depend on batching."""

    def __init__(
        self,
        module: Any,
        obs_stats: tuple[np.ndarray, np.ndarray, float] | None = None,
        name: str = "rllib_ppo",
    ) -> None:
        self.module = module
        self.obs_stats = obs_stats
        self.name = name

    def start(self, n: int) -> None:
        return None

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        if self.obs_stats is None:
            return x
        mean, std, clip = self.obs_stats
        z = (x - mean) / (std + SMALL_NUMBER)
        if clip:
            z = np.clip(z, -clip, clip)
        return z.astype(np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        x = self.normalize(obs)
        n, b = len(x), POLICY_BLOCK
        pad = (-n) % b
        if pad:
            x = np.concatenate([x, np.zeros((pad, *x.shape[1:]), dtype=np.float32)])
        dist_cls = self.module.get_inference_action_dist_cls()
        parts = []
        with torch.no_grad():
            for s in range(0, n, b):
                out = self.module.forward_inference({"obs": torch.from_numpy(x[s : s + b])})
                dist = dist_cls.from_logits(out["action_dist_inputs"]).to_deterministic()
                parts.append(dist.sample().numpy())
        return np.clip(np.concatenate(parts)[:n], -1.0, 1.0).astype(np.float32)


def load_controller(run_dir: str | Path) -> tuple[RLModuleController, dict[str, Any]]:
    """The controller of an ``aifm rllib`` run folder (its final policy and observation
    statistics) and the run's configuration."""
    rd = Path(run_dir)
    rllib_run_files(rd)
    cfg = read_yaml(rd / "config.yml")
    module = RLModule.from_checkpoint(str((rd / RLLIB_MODULE_DIR).resolve()))
    stats = None
    if (rd / "obs_stats.npz").is_file():
        z = np.load(rd / "obs_stats.npz")
        stats = (np.array(z["mean"]), np.array(z["std"]), float(z["clip"]))
    return RLModuleController(module, stats), cfg
