"""The CAPS action-smoothness term (``smoothness:`` in a training entry): it enters PPO's loss
exactly as documented, it makes a trained policy smoother, a run with it saves and reloads, and
bad settings are clear errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from aifm import ConfigError
from aifm.runs import load_run
from aifm.training.hyperparams import build_policy, lint_entry, load_hyperparams
from aifm.training.smoothness import SmoothActorCriticPolicy
from aifm.training.train import train
from gymnasium import spaces
from stable_baselines3.common.utils import LinearSchedule

TINY = {"n_steps": 64, "batch_size": 128, "n_epochs": 4, "env_kwargs": {"max_episode_steps": 64}}


def _policy(coef: float, ent: float = 1e-3) -> SmoothActorCriticPolicy:
    th.manual_seed(0)
    return SmoothActorCriticPolicy(
        spaces.Box(-5, 5, (7,), np.float32),
        spaces.Box(-1, 1, (2,), np.float32),
        LinearSchedule(1e-3, 0, 1),
        use_sde=True,
        smoothness_coef=coef,
        smoothness_sigma=0.3,
        loss_ent_coef=ent,
    )


def test_term_enters_the_entropy_as_coef_over_ent_coef_times_the_penalty() -> None:
    """PPO's loss gains ``ent_coef · mean(scale · ‖Δμ‖²) = coef · mean(‖Δμ‖²)``."""
    pol = _policy(coef=5.0, ent=1e-3)
    obs = th.randn(32, 7)
    act = th.rand(32, 2) * 2 - 1
    pol.smoothness_coef = 0.0
    _, lp0, ent0 = pol.evaluate_actions(obs, act)
    pol.smoothness_coef = 5.0
    th.manual_seed(7)
    _, lp1, ent1 = pol.evaluate_actions(obs, act)
    th.manual_seed(7)
    pen = pol.smoothness_penalty(obs)
    assert ent0 is not None and ent1 is not None
    assert th.equal(lp0, lp1)  # the likelihood ratio is untouched
    assert (pen > 0).all()
    th.testing.assert_close(1e-3 * (ent0 - ent1), 5.0 * pen)


def test_penalty_is_the_squared_change_of_the_mean_action() -> None:
    pol = _policy(coef=1.0)
    obs = th.randn(16, 7)
    th.manual_seed(3)
    eps = th.randn_like(obs)
    th.manual_seed(3)
    pen = pol.smoothness_penalty(obs)
    ref = ((pol.mean_action(obs) - pol.mean_action(obs + 0.3 * eps)) ** 2).sum(dim=1)
    th.testing.assert_close(pen, ref)
    mu, _, _ = pol.forward(obs, deterministic=True)
    th.testing.assert_close(pol.mean_action(obs), mu)  # no squashing: μ is the action


def _lipschitz(run: Path) -> float:
    """Mean ‖μ(s) − μ(s + 0.2ε)‖² of a run's policy over normalised observations."""
    _, model, _ = load_run(run, "final")
    th.manual_seed(1)
    obs = th.randn(512, model.observation_space.shape[0])
    pol = model.policy
    with th.no_grad():
        mu = pol.mean_action(obs) if hasattr(pol, "mean_action") else pol(obs, True)[0]
        mu2 = (
            pol.mean_action(obs + 0.2 * th.randn_like(obs))
            if hasattr(pol, "mean_action")
            else pol(obs + 0.2 * th.randn_like(obs), True)[0]
        )
    return float(((mu - mu2) ** 2).sum(dim=1).mean())


def test_smoothness_makes_the_trained_policy_smoother_and_reloads(tmp_path: Path) -> None:
    common: dict[str, Any] = dict(
        n_envs=4,
        timesteps=1024,
        seed=5,
        eval_freq=0,
        checkpoint_freq=0,
        progress_bar=False,
        verbose=0,
    )
    hp = dict(TINY, ent_coef=1e-4, learning_rate=3e-3, use_sde=True)
    train("ppo", "AIFM/Heading-v1", out=tmp_path / "plain", hyperparams=hp, **common)
    smooth = dict(hp, smoothness={"coef": 100.0, "sigma": 0.2})
    train("ppo", "AIFM/Heading-v1", out=tmp_path / "smooth", hyperparams=smooth, **common)
    _, model, _ = load_run(tmp_path / "smooth", "final")
    pol = model.policy
    assert isinstance(pol, SmoothActorCriticPolicy)
    assert (pol.smoothness_coef, pol.smoothness_sigma, pol.loss_ent_coef) == (100.0, 0.2, 1e-4)
    plain, smoothed = _lipschitz(tmp_path / "plain"), _lipschitz(tmp_path / "smooth")
    assert smoothed < 0.5 * plain, (plain, smoothed)


def test_build_policy_picks_the_smooth_class_only_when_configured() -> None:
    hp = load_hyperparams("ppo", "AIFM/Heading-v0", overrides={"ent_coef": 1e-4})
    assert build_policy(hp) == "MlpPolicy"
    hp = load_hyperparams(
        "ppo", "AIFM/Heading-v0", overrides={"ent_coef": 1e-4, "smoothness": {"coef": 2}}
    )
    assert build_policy(hp) is SmoothActorCriticPolicy


@pytest.mark.parametrize(
    ("algo", "entry", "match"),
    [
        ("sac", {"smoothness": {"coef": 1.0}}, r"smoothness only applies to ppo, a2c"),
        ("ppo", {"smoothness": {"coef": 1.0}}, r"needs ent_coef > 0"),
        ("ppo", {"ent_coef": 1e-4, "smoothness": {"coef": -1.0}}, r"coef = -1.0 must be ≥ 0"),
        ("ppo", {"ent_coef": 1e-4, "smoothness": {"coef": 1, "sigma": 0}}, r"sigma = 0.0"),
        ("ppo", {"ent_coef": 1e-4, "smoothness": {"coef": 1, "lam": 2}}, r"smoothness.lam"),
        ("ppo", {"ent_coef": 1e-4, "smoothness": {"sigma": 0.1}}, r"coef is required"),
        ("ppo", {"ent_coef": 1e-4, "smoothness": 3}, r"must be a mapping"),
        ("ppo", {"ent_coef": 1e-4, "smoothness": {"coef": "x"}}, r"coef = 'x' must be a num"),
    ],
)
def test_bad_smoothness_settings_are_clear_errors(
    algo: str, entry: dict[str, Any], match: str
) -> None:
    with pytest.raises(ConfigError, match=match):
        lint_entry(algo, "AIFM/Heading-v0", entry)
