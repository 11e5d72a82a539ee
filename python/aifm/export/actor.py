"""The deterministic actor of a trained stable-baselines3 policy as plain arrays.

:func:`actor_from_run` reads a run folder (:func:`aifm.evaluate.run_files`) and returns an
:class:`Actor`: the observation normalisation of the run's ``VecNormalize`` statistics, the
actor MLP's layers and the output transform that turns the last layer into an action, exactly
as ``model.predict(vec_normalize.normalize_obs(obs), deterministic=True)`` computes it:

1. ``z = clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)`` in float64 (numpy,
   as ``VecNormalize``), rounded to float32 (the network's input); no normalisation if the
   run did not normalise observations;
2. hidden layers ``h = act(W h + b)`` (float32; ``act`` is the run's ``activation_fn``: tanh
   or ReLU), then the linear output layer;
3. the output transform: ``clip`` to the action bounds (PPO, A2C: the Gaussian's mean,
   clipped by ``predict``) or ``tanh`` then ``low + 0.5 (y + 1) (high - low)`` (SAC: the
   squashed Gaussian's mode; TD3: the deterministic actor's ``Tanh``; ``predict`` unscales).

Both writers, :mod:`aifm.export.onnx` and :mod:`aifm.export.flat`, take an :class:`Actor`, so
the layer list is read from SB3 in one place.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ConfigError
from ..runs import load_run

__all__ = [
    "ACTION_LAYOUT",
    "ACTIVATIONS",
    "OUTPUTS",
    "Actor",
    "actor_from_model",
    "actor_from_run",
    "metadata",
]

ACTIVATIONS = ("tanh", "relu")
"""Hidden-layer activations an export supports (``policy_kwargs.activation_fn``)."""
OUTPUTS = ("clip", "tanh")
"""Output transforms: ``clip`` to the action bounds, or ``tanh`` then rescale to them."""
ACTION_LAYOUT = (
    "[0] gearbox offset command x actuator travel (> 0 toward the right wing), "
    "[1] throttle, ESC duty = (a + 1) / 2"
)
"""The ``action_layout`` metadata of both exports."""


@dataclass
class Actor:
    """A deterministic MLP actor with its observation normalisation (see the module doc).

    ``weights[k]`` has shape ``(out, in)`` (float32, as ``torch.nn.Linear``), ``biases[k]``
    ``(out,)``; ``activation`` follows every layer but the last. ``obs_mean`` and ``obs_std``
    (float64, ``std = sqrt(var + epsilon)``) are None without normalisation."""

    algo: str
    env_id: str
    env_kwargs: dict[str, Any]
    weights: list[np.ndarray]
    biases: list[np.ndarray]
    activation: str
    output: str
    action_low: np.ndarray
    action_high: np.ndarray
    obs_mean: np.ndarray | None = None
    obs_std: np.ndarray | None = None
    clip_obs: float = 10.0
    obs_names: list[str] = field(default_factory=list)
    source: dict[str, str] = field(default_factory=dict)

    @property
    def obs_dim(self) -> int:
        return int(self.weights[0].shape[1])

    @property
    def act_dim(self) -> int:
        return int(self.weights[-1].shape[0])

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Step 1 of the module doc: what the network sees, float32."""
        x = np.asarray(obs, dtype=np.float32)
        if self.obs_mean is None or self.obs_std is None:
            return x
        z = np.clip((x - self.obs_mean) / self.obs_std, -self.clip_obs, self.clip_obs)
        return z.astype(np.float32)


_ACT_NAMES = {"Tanh": "tanh", "ReLU": "relu"}


def _layers(modules: list[Any], what: str) -> tuple[list[np.ndarray], list[np.ndarray], str, bool]:
    """Weights, biases and the hidden activation of an alternating ``Linear``/activation
    sequence; the last flag says whether it ended with a ``Tanh`` (TD3's actor)."""
    import torch.nn as nn

    weights: list[np.ndarray] = []
    biases: list[np.ndarray] = []
    acts: list[str] = []
    final_tanh = False
    for k, m in enumerate(modules):
        if isinstance(m, nn.Linear):
            if len(weights) > len(acts):
                raise ConfigError(f"{what}: two Linear layers without an activation between")
            weights.append(m.weight.detach().cpu().numpy().astype(np.float32, copy=True))
            b = m.bias
            bias = np.zeros(m.out_features) if b is None else b.detach().cpu().numpy()
            biases.append(bias.astype(np.float32, copy=True))
        elif type(m).__name__ in _ACT_NAMES:
            if len(acts) >= len(weights):
                raise ConfigError(f"{what}: an activation without a Linear layer before it")
            if k == len(modules) - 1 and type(m).__name__ == "Tanh":
                final_tanh = True
            else:
                acts.append(_ACT_NAMES[type(m).__name__])
        else:
            raise ConfigError(
                f"{what}: layer {type(m).__name__} is not supported (an export takes MLPs of "
                f"Linear layers with {' or '.join(ACTIVATIONS)} activations)"
            )
    if not weights:
        raise ConfigError(f"{what}: no Linear layer")
    if len(set(acts)) > 1:
        raise ConfigError(f"{what}: mixed activations {sorted(set(acts))} are not supported")
    return weights, biases, acts[0] if acts else "tanh", final_tanh


def actor_from_model(
    model: Any,
    vecnorm: Any,
    algo: str,
    env_id: str,
    env_kwargs: dict[str, Any] | None = None,
    obs_names: list[str] | None = None,
    source: dict[str, str] | None = None,
) -> Actor:
    """The :class:`Actor` of an SB3 ``model`` (PPO, A2C, SAC, TD3 with ``MlpPolicy``) and its
    ``VecNormalize`` (or None)."""
    from gymnasium import spaces
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    algo = algo.lower()
    space = policy.action_space
    if not isinstance(space, spaces.Box):
        raise ConfigError(f"{algo}: only Box action spaces can be exported, not {space}")
    # gSDE changes the exploration noise only: PPO's and A2C's deterministic action is still
    # action_net(latent), unless the distribution squashes it (squash_output)
    if getattr(policy, "use_sde", False) and (
        algo not in ("ppo", "a2c") or getattr(policy, "squash_output", False)
    ):
        raise ConfigError(
            f"{algo}: policies with gSDE (use_sde) are supported for PPO and A2C without "
            "squash_output only"
        )
    if algo in ("ppo", "a2c"):
        extractor = policy.pi_features_extractor
        mods = [*policy.mlp_extractor.policy_net, policy.action_net]
        output = "clip"
    elif algo == "sac":
        extractor = policy.actor.features_extractor
        mods = [*policy.actor.latent_pi, policy.actor.mu]
        output = "tanh"
    elif algo == "td3":
        extractor = policy.actor.features_extractor
        mods = list(policy.actor.mu)
        output = "tanh"
    else:
        raise ConfigError(f"algorithm {algo!r} cannot be exported: expected ppo, a2c, sac or td3")
    if not isinstance(extractor, FlattenExtractor):
        raise ConfigError(
            f"{algo}: features extractor {type(extractor).__name__} is not supported "
            "(an export takes MlpPolicy, whose extractor flattens the observation)"
        )
    weights, biases, activation, final_tanh = _layers(mods, f"{algo} actor")
    if algo == "td3" and not final_tanh:
        raise ConfigError("td3 actor: expected a final Tanh (SB3's squashed deterministic actor)")
    if algo != "td3" and final_tanh:  # a Tanh after the output layer that SB3 does not add
        raise ConfigError(f"{algo} actor: unexpected Tanh after the output layer")
    mean = std = None
    clip_obs = 10.0
    if vecnorm is not None and getattr(vecnorm, "norm_obs", False):
        mean = np.array(vecnorm.obs_rms.mean, dtype=np.float64)
        std = np.sqrt(np.array(vecnorm.obs_rms.var, dtype=np.float64) + vecnorm.epsilon)
        clip_obs = float(vecnorm.clip_obs)
    return Actor(
        algo=algo,
        env_id=env_id,
        env_kwargs=dict(env_kwargs or {}),
        weights=weights,
        biases=biases,
        activation=activation,
        output=output,
        action_low=np.asarray(space.low, dtype=np.float32).copy(),
        action_high=np.asarray(space.high, dtype=np.float32).copy(),
        obs_mean=mean,
        obs_std=std,
        clip_obs=clip_obs,
        obs_names=list(obs_names or []),
        source=dict(source or {}),
    )


def obs_names_of(env_id: str, env_kwargs: dict[str, Any]) -> list[str]:
    """The observation layout of an env: ``name [unit]`` per entry (``env.obs_fields``)."""
    from ..envs.env import AifmEnv
    from ..envs.registry import env_id_of

    env = AifmEnv(env_id_of(env_id), **env_kwargs)
    try:
        out = []
        for f in env.obs_fields:
            unit = f.get("unit") or ""
            out.append(f"{f['name']} [{unit}]" if unit and unit != "-" else str(f["name"]))
        return out
    finally:
        env.close()


def actor_from_run(run_dir: str | Path, model: str = "best") -> Actor:
    """The :class:`Actor` of a run folder made by ``aifm train`` (``model``: ``best``,
    ``final`` or a ``.zip`` in the folder, as for ``aifm evaluate``)."""
    cfg, mdl, vecnorm = load_run(run_dir, model)
    env_id = str(cfg["env_id"])
    kw = dict(cfg.get("hyperparams", {}).get("env_kwargs") or {})
    return actor_from_model(
        mdl,
        vecnorm,
        str(cfg["algo"]),
        env_id,
        kw,
        obs_names=obs_names_of(env_id, kw),
        source={"run": str(run_dir), "model": Path(cfg["_model_path"]).name},
    )


def metadata(actor: Actor) -> dict[str, str]:
    """The descriptive metadata both exports carry (strings; see :mod:`aifm.export.onnx`)."""
    from .._provenance import __version__

    norm = "none"
    if actor.obs_mean is not None:
        norm = f"VecNormalize: clip((obs - mean) / sqrt(var + eps), +-{actor.clip_obs:g}) in f64"
    return {
        "aifm_version": __version__,
        "env_id": actor.env_id,
        "env_kwargs": json.dumps(actor.env_kwargs, sort_keys=True),
        "algo": actor.algo,
        "obs_dim": str(actor.obs_dim),
        "act_dim": str(actor.act_dim),
        "obs_layout": json.dumps(actor.obs_names),
        "action_layout": ACTION_LAYOUT,
        "normalization": norm,
        "activation": actor.activation,
        "output": actor.output,
        "source_run": actor.source.get("run", ""),
        "source_model": actor.source.get("model", ""),
    }
