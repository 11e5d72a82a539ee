"""Action-smoothness regularisation of on-policy actor-critic training (PPO, A2C): the spatial
term of CAPS (Mysore, Mabsout, Mancuso and Saenko, "Regularizing action policies for smooth
control with reinforcement learning", ICRA 2021).

Model. With μ(s) the policy's mean action (before any squashing, action units) and s the
observation the policy sees (after ``VecNormalize``, so in normalised units), the term

    L_S = coef · E_s E_ε ‖μ(s) − μ(s + σ·ε)‖²,    ε ~ N(0, I),

is added to the algorithm's loss over each minibatch. It bounds how much the action may change
when the observation changes by about σ (sensor noise and the flap-rate shake are of that
size): a policy trained with it does not chatter at the control rate, which a real gearbox
servo and ESC could not follow (issue 17: PPO's mean ``|Δa|`` per step 0.54 without it, PID
0.011). CAPS' temporal term (μ(s_t) against μ(s_{t+1})) needs the next observation, which an
SB3 rollout minibatch does not carry, and is not implemented.

How it reaches the loss without changing stable-baselines3: PPO and A2C add
``ent_coef · (−mean(entropy))`` to their loss, with ``entropy`` what the policy's
``evaluate_actions`` returns. :class:`SmoothActorCriticPolicy` returns
``entropy − (coef / ent_coef) · ‖Δμ‖²`` per sample, so the loss gains exactly ``+L_S``. Hence
the entry must have ``ent_coef > 0`` (a small value such as 1e-4 leaves the entropy bonus
negligible); the logged ``train/entropy_loss`` then includes the term.

Configured by the reserved key ``smoothness: {coef: 10.0, sigma: 0.2}`` of a training entry
(:mod:`aifm.training.hyperparams`); :func:`policy_for` picks this policy class and its keywords.
The noise ε comes from torch's generator, which SB3 seeds from the run's seed: a run stays
reproducible.
"""

from __future__ import annotations

from typing import Any

import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy

from .._errors import ConfigError

__all__ = ["SMOOTHNESS_ALGOS", "SMOOTHNESS_KEYS", "SmoothActorCriticPolicy", "check_smoothness"]

SMOOTHNESS_ALGOS = ("ppo", "a2c")
"""Algorithms whose loss takes the term (an entropy bonus over ``evaluate_actions``)."""

SMOOTHNESS_KEYS = {"coef": "weight of the term (≥ 0)", "sigma": "σ, normalised obs units (> 0)"}
"""Keys of the ``smoothness`` mapping and what they are."""


class SmoothActorCriticPolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` (``MlpPolicy``) whose ``evaluate_actions`` carries the CAPS spatial
    smoothness term (see the module docstring).

    Args:
        smoothness_coef: coef, the weight of ``E‖μ(s) − μ(s + σε)‖²`` in the loss (≥ 0).
        smoothness_sigma: σ, the standard deviation of the observation perturbation, in the
            units of the observation the policy receives (> 0).
        loss_ent_coef: the algorithm's ``ent_coef`` (> 0), which scales the entropy term the
            smoothness term rides on; the trainer sets it from the entry.
        *args, **kwargs: as :class:`stable_baselines3.common.policies.ActorCriticPolicy`.
    """

    def __init__(
        self,
        *args: Any,
        smoothness_coef: float = 0.0,
        smoothness_sigma: float = 0.2,
        loss_ent_coef: float = 1.0,
        **kwargs: Any,
    ) -> None:
        if not smoothness_coef >= 0.0:
            raise ConfigError(f"smoothness.coef = {smoothness_coef!r} must be ≥ 0")
        if not smoothness_sigma > 0.0:
            raise ConfigError(f"smoothness.sigma = {smoothness_sigma!r} must be > 0")
        if not loss_ent_coef > 0.0:
            raise ConfigError(f"ent_coef = {loss_ent_coef!r} must be > 0 with smoothness")
        self.smoothness_coef = float(smoothness_coef)
        self.smoothness_sigma = float(smoothness_sigma)
        self.loss_ent_coef = float(loss_ent_coef)
        super().__init__(*args, **kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            smoothness_coef=self.smoothness_coef,
            smoothness_sigma=self.smoothness_sigma,
            loss_ent_coef=self.loss_ent_coef,
        )
        return data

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
        if self.smoothness_coef == 0.0:
            return values, log_prob, entropy
        if entropy is None:  # what PPO and A2C use in its place (squashed gSDE)
            entropy = -log_prob
        scale = self.smoothness_coef / self.loss_ent_coef
        return values, log_prob, entropy - scale * self.smoothness_penalty(obs)


def check_smoothness(algo: str, entry: dict[str, Any], where: str) -> dict[str, float]:
    """Validate an entry's ``smoothness`` mapping; returns ``{coef, sigma}`` as floats. Raises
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
    for k, default in (("coef", None), ("sigma", 0.2)):
        v = sm.get(k, default)
        if v is None:
            raise ConfigError(f"{where}.smoothness.coef is required")
        try:
            out[k] = float(v)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{where}.smoothness.{k} = {v!r} must be a number") from e
    if not out["coef"] >= 0.0:
        raise ConfigError(f"{where}.smoothness.coef = {out['coef']} must be ≥ 0")
    if not out["sigma"] > 0.0:
        raise ConfigError(f"{where}.smoothness.sigma = {out['sigma']} must be > 0")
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
