"""Action-smoothness regularisation of on-policy actor-critic training (PPO, A2C): the spatial
term of CAPS (Mysore, Mabsout, Mancuso and Saenko, "Regularizing action policies for smooth
control with reinforcement learning", ICRA 2021).

Model. With μ(s) the policy's mean action (before any squashing, action units) and s the
observation the policy sees (after ``VecNormalize``, so in normalised units), the terms

    L_S = coef     · E_s E_ε ‖μ(s) − μ(s + σ·ε)‖²,    ε ~ N(0, I)     (spatial)
    L_T = temporal · E_t ‖μ(s_t) − μ(s_{t+1})‖²                        (temporal)

are added to the algorithm's loss over each minibatch. L_S bounds how much the action may
change when the observation changes by about σ (sensor noise is of that size); L_T, over
consecutive observations of one episode, how much it changes from one control step to the next
(the flap-rate shake the IMU and encoder see changes the observation by more than σ). A policy
trained with them does not chatter at the control rate, which a real gearbox servo and ESC
could not follow (issue 17: PPO's mean ``|Δa|`` per step 0.54 without them, PID 0.011). An SB3
minibatch does not carry s_{t+1}: :class:`TemporalPairs`, a callback, hands the policy the
pairs (s_t, s_{t+1}) of the last rollout (both in the rollout buffer, not across an episode
start), and each minibatch draws as many pairs at random.

How it reaches the loss without changing stable-baselines3: PPO and A2C add
``ent_coef · (−mean(entropy))`` to their loss, with ``entropy`` what the policy's
``evaluate_actions`` returns. :class:`SmoothActorCriticPolicy` returns
``entropy − (coef · ‖Δμ_S‖² + temporal · ‖Δμ_T‖²) / ent_coef`` per sample, so the loss gains
exactly ``+L_S + L_T``. Hence
the entry must have ``ent_coef > 0`` (a small value such as 1e-4 leaves the entropy bonus
negligible); the logged ``train/entropy_loss`` then includes the term.

Configured by the reserved key ``smoothness: {coef: 10.0, sigma: 0.2, temporal: 10.0}`` of a
training entry (:mod:`aifm.training.hyperparams`); ``build_policy`` picks this policy class and
``build_model_kwargs`` its keywords; the trainer adds :class:`TemporalPairs`. The noise ε and
the pair draws come from torch's generator, which SB3 seeds from the run's seed: a run stays
reproducible.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import ActorCriticPolicy

from .._errors import ConfigError

__all__ = [
    "SMOOTHNESS_ALGOS",
    "SMOOTHNESS_KEYS",
    "SmoothActorCriticPolicy",
    "TemporalPairs",
    "check_smoothness",
]

SMOOTHNESS_ALGOS = ("ppo", "a2c")
"""Algorithms whose loss takes the term (an entropy bonus over ``evaluate_actions``)."""

SMOOTHNESS_KEYS = {
    "coef": "weight of the spatial term (≥ 0; default 0)",
    "sigma": "σ of the spatial term, normalised obs units (> 0; default 0.2)",
    "temporal": "weight of the temporal term (≥ 0; default 0)",
}
"""Keys of the ``smoothness`` mapping and what they are."""


class SmoothActorCriticPolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` (``MlpPolicy``) whose ``evaluate_actions`` carries the CAPS spatial
    smoothness term (see the module docstring).

    Args:
        smoothness_coef: coef, the weight of ``E‖μ(s) − μ(s + σε)‖²`` in the loss (≥ 0).
        smoothness_sigma: σ, the standard deviation of the observation perturbation, in the
            units of the observation the policy receives (> 0).
        smoothness_temporal: the weight of ``E‖μ(s_t) − μ(s_{t+1})‖²`` (≥ 0), over the pairs
            :meth:`set_temporal_pairs` was last given (none: no term).
        loss_ent_coef: the algorithm's ``ent_coef`` (> 0), which scales the entropy term the
            smoothness term rides on; the trainer sets it from the entry.
        *args, **kwargs: as :class:`stable_baselines3.common.policies.ActorCriticPolicy`.
    """

    def __init__(
        self,
        *args: Any,
        smoothness_coef: float = 0.0,
        smoothness_sigma: float = 0.2,
        smoothness_temporal: float = 0.0,
        loss_ent_coef: float = 1.0,
        **kwargs: Any,
    ) -> None:
        if not smoothness_coef >= 0.0:
            raise ConfigError(f"smoothness.coef = {smoothness_coef!r} must be ≥ 0")
        if not smoothness_sigma > 0.0:
            raise ConfigError(f"smoothness.sigma = {smoothness_sigma!r} must be > 0")
        if not smoothness_temporal >= 0.0:
            raise ConfigError(f"smoothness.temporal = {smoothness_temporal!r} must be ≥ 0")
        if not loss_ent_coef > 0.0:
            raise ConfigError(f"ent_coef = {loss_ent_coef!r} must be > 0 with smoothness")
        self.smoothness_coef = float(smoothness_coef)
        self.smoothness_sigma = float(smoothness_sigma)
        self.smoothness_temporal = float(smoothness_temporal)
        self.loss_ent_coef = float(loss_ent_coef)
        self._pairs: tuple[th.Tensor, th.Tensor] | None = None
        super().__init__(*args, **kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            smoothness_coef=self.smoothness_coef,
            smoothness_sigma=self.smoothness_sigma,
            smoothness_temporal=self.smoothness_temporal,
            loss_ent_coef=self.loss_ent_coef,
        )
        return data

    def set_temporal_pairs(self, obs: th.Tensor, next_obs: th.Tensor) -> None:
        """The consecutive observations (s_t, s_{t+1}), row by row, the temporal term draws
        from (empty: no term)."""
        if obs.shape != next_obs.shape:
            raise ValueError(f"pairs of unequal shapes {obs.shape} and {next_obs.shape}")
        self._pairs = (obs, next_obs) if len(obs) else None

    def mean_action(self, obs: th.Tensor) -> th.Tensor:
        """μ(s): the actor's mean action, before any squashing (action units)."""
        features = super().extract_features(obs, self.pi_features_extractor)
        assert isinstance(features, th.Tensor)  # a Box observation (MlpPolicy)
        return self.action_net(self.mlp_extractor.forward_actor(features))

    def smoothness_penalty(self, obs: th.Tensor) -> th.Tensor:
        """Per sample ``‖μ(s) − μ(s + σε)‖²`` (action units²), one fresh ε per sample."""
        noisy = obs + self.smoothness_sigma * th.randn_like(obs)
        return ((self.mean_action(obs) - self.mean_action(noisy)) ** 2).sum(dim=1)

    def evaluate_actions(
        self, obs: Any, actions: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor | None]:
        values, log_prob, entropy = super().evaluate_actions(obs, actions)
        temporal = self.smoothness_temporal > 0.0 and self._pairs is not None
        if self.smoothness_coef == 0.0 and not temporal:
            return values, log_prob, entropy
        if entropy is None:  # what PPO and A2C use in its place (squashed gSDE)
            entropy = -log_prob
        penalty = th.zeros_like(log_prob)
        if self.smoothness_coef > 0.0:
            penalty = penalty + self.smoothness_coef * self.smoothness_penalty(obs)
        if temporal:
            penalty = penalty + self.smoothness_temporal * self.temporal_penalty(len(log_prob))
        return values, log_prob, entropy - penalty / self.loss_ent_coef

    def temporal_penalty(self, n: int) -> th.Tensor:
        """``‖μ(s_t) − μ(s_{t+1})‖²`` (action units²) of ``n`` pairs drawn at random."""
        assert self._pairs is not None
        a, b = self._pairs
        idx = th.randint(len(a), (n,), device=a.device)
        return ((self.mean_action(a[idx]) - self.mean_action(b[idx])) ** 2).sum(dim=1)


class TemporalPairs(BaseCallback):
    """At the end of each rollout, give the policy the rollout buffer's pairs of consecutive
    observations of one env within one episode (for the temporal smoothness term)."""

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        policy = self.model.policy
        buf = getattr(self.model, "rollout_buffer", None)  # on-policy algorithms only
        obs = getattr(buf, "observations", None)  # (n_steps, n_envs, obs_dim), not yet flat
        if not isinstance(policy, SmoothActorCriticPolicy) or not isinstance(obs, np.ndarray):
            return
        same = buf.episode_starts[1:] == 0  # type: ignore[union-attr]  # s_{t+1} in s_t's episode
        device = policy.device
        policy.set_temporal_pairs(
            th.as_tensor(obs[:-1][same], device=device), th.as_tensor(obs[1:][same], device=device)
        )


def check_smoothness(algo: str, entry: dict[str, Any], where: str) -> dict[str, float]:
    """Validate an entry's ``smoothness`` mapping; returns ``{coef, sigma, temporal}`` as
    floats. Raises
    :class:`ConfigError` naming the key."""
    sm = entry.get("smoothness")
    if not isinstance(sm, dict):
        raise ConfigError(
            f"{where}.smoothness must be a mapping such as {{coef: 10.0, sigma: 0.2}}, got {sm!r}"
        )
    if algo.lower() not in SMOOTHNESS_ALGOS:
        raise ConfigError(f"{where}.smoothness only applies to {', '.join(SMOOTHNESS_ALGOS)}")
    for k in sm:
        if k not in SMOOTHNESS_KEYS:
            raise ConfigError(
                f"{where}.smoothness.{k}: unknown key (expected "
                + ", ".join(f"{n}: {d}" for n, d in SMOOTHNESS_KEYS.items())
                + ")"
            )
    out: dict[str, float] = {}
    for k, default in (("coef", 0.0), ("sigma", 0.2), ("temporal", 0.0)):
        v = sm.get(k, default)
        try:
            out[k] = float(v)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{where}.smoothness.{k} = {v!r} must be a number") from e
    if not out["coef"] >= 0.0:
        raise ConfigError(f"{where}.smoothness.coef = {out['coef']} must be ≥ 0")
    if not out["sigma"] > 0.0:
        raise ConfigError(f"{where}.smoothness.sigma = {out['sigma']} must be > 0")
    if not out["temporal"] >= 0.0:
        raise ConfigError(f"{where}.smoothness.temporal = {out['temporal']} must be ≥ 0")
    if entry.get("policy", "MlpPolicy") != "MlpPolicy":
        raise ConfigError(f"{where}.smoothness needs policy: MlpPolicy")
    try:
        ent = float(entry.get("ent_coef", 0.0))
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{where}.ent_coef must be a number") from e
    if not ent > 0.0:
        raise ConfigError(
            f"{where}.smoothness needs ent_coef > 0 (e.g. 1.0e-4): the term enters the loss "
            f"through the entropy bonus, scaled by 1 / ent_coef (got ent_coef = {ent})"
        )
    return out
