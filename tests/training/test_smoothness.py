"""The CAPS action-smoothness term (``smoothness:`` in a training entry): it enters PPO's loss
exactly as documented, it makes a trained policy smoother, a run with it saves and reloads, and
bad settings are clear errors."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
import torch as th
from aifm import ConfigError
from aifm.runs import load_run
from aifm.sb3 import AifmVecEnv
from aifm.training.hyperparams import build_policy, lint_entry, load_hyperparams
from aifm.training.smoothness import SmoothActorCriticPolicy, TemporalPairs
from aifm.training.train import train
from gymnasium import spaces
from stable_baselines3.common.utils import LinearSchedule

TINY = {"n_steps": 64, "batch_size": 128, "n_epochs": 4, "env_kwargs": {"max_episode_steps": 64}}


def _policy(coef: float, ent: float = 1e-3, temporal: float = 0.0) -> SmoothActorCriticPolicy:
    th.manual_seed(0)
    return SmoothActorCriticPolicy(
        spaces.Box(-5, 5, (7,), np.float32),
        spaces.Box(-1, 1, (2,), np.float32),
        LinearSchedule(1e-3, 0, 1),
        use_sde=True,
        smoothness_coef=coef,
        smoothness_sigma=0.3,
        smoothness_temporal=temporal,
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


def test_temporal_term_draws_pairs_and_enters_the_entropy() -> None:
    pol = _policy(coef=0.0, ent=1e-3, temporal=4.0)
    obs, act = th.randn(32, 7), th.rand(32, 2) * 2 - 1
    _, _, ent0 = pol.evaluate_actions(obs, act)  # no pairs yet: no term
    a, b = th.randn(10, 7), th.randn(10, 7)
    pol.set_temporal_pairs(a, b)
    th.manual_seed(11)
    _, _, ent1 = pol.evaluate_actions(obs, act)
    th.manual_seed(11)
    pen = pol.temporal_penalty(32)
    assert ent0 is not None and ent1 is not None and (pen > 0).all()
    th.testing.assert_close(1e-3 * (ent0 - ent1), 4.0 * pen)
    th.manual_seed(11)
    idx = th.randint(10, (32,))
    ref = ((pol.mean_action(a[idx]) - pol.mean_action(b[idx])) ** 2).sum(dim=1)
    th.testing.assert_close(pen, ref)


def test_temporal_pairs_are_consecutive_steps_of_one_episode() -> None:
    """Pairs (s_t, s_{t+1}) of each env, never across an episode start."""
    pol = _policy(coef=0.0, temporal=1.0)
    n_steps, n_envs = 5, 3
    obs = np.arange(n_steps * n_envs * 7, dtype=np.float32).reshape(n_steps, n_envs, 7)
    starts = np.zeros((n_steps, n_envs), np.float32)
    starts[0] = 1.0
    starts[3, 1] = 1.0  # env 1 starts a new episode at step 3
    cb = TemporalPairs()
    cb.model = SimpleNamespace(  # type: ignore[assignment]
        policy=pol, rollout_buffer=SimpleNamespace(observations=obs, episode_starts=starts)
    )
    cb.on_rollout_end()
    assert pol._pairs is not None
    a, b = pol._pairs
    assert len(a) == (n_steps - 1) * n_envs - 1
    got = {(int(x[0]), int(y[0])) for x, y in zip(a, b, strict=True)}
    want = {
        (int(obs[t, e, 0]), int(obs[t + 1, e, 0]))
        for t in range(n_steps - 1)
        for e in range(n_envs)
        if not (t == 2 and e == 1)
    }
    assert got == want


def _action_change(run: Path) -> float:
    """The run's mean ``|Δa|`` per control step (½ Σ over both actions, as the evaluation's
    ``mean_abs_action_change``) over 4 envs × 64 steps of its env."""
    _, model, vecnorm = load_run(run, "final")
    venv = AifmVecEnv("AIFM/Heading-v1", n_envs=4, seed=123)
    obs = vecnorm.normalize_obs(venv.reset())
    prev, total = None, 0.0
    for _ in range(63):
        a = np.clip(model.predict(obs, deterministic=True)[0], -1, 1)
        if prev is not None:
            total += 0.5 * float(np.abs(a - prev).sum(axis=1).mean())
        prev = a
        obs = vecnorm.normalize_obs(venv.step(a)[0])
    return total / 62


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
    # the shipped Heading-v1 entry sets both terms: each run sets both here
    off = {"coef": 0.0, "temporal": 0.0}
    hp = dict(TINY, ent_coef=1e-4, learning_rate=3e-3, use_sde=True, smoothness=off)
    train("ppo", "AIFM/Heading-v1", out=tmp_path / "plain", hyperparams=hp, **common)
    smooth = dict(hp, smoothness={"coef": 100.0, "sigma": 0.2, "temporal": 0.0})
    train("ppo", "AIFM/Heading-v1", out=tmp_path / "smooth", hyperparams=smooth, **common)
    _, model, _ = load_run(tmp_path / "smooth", "final")
    pol = model.policy
    assert isinstance(pol, SmoothActorCriticPolicy)
    assert (pol.smoothness_coef, pol.smoothness_sigma, pol.loss_ent_coef) == (100.0, 0.2, 1e-4)
    assert pol.smoothness_temporal == 0.0
    plain, smoothed = _lipschitz(tmp_path / "plain"), _lipschitz(tmp_path / "smooth")
    assert smoothed < 0.5 * plain, (plain, smoothed)
    temporal = dict(hp, smoothness={"coef": 0.0, "temporal": 100.0})
    train("ppo", "AIFM/Heading-v1", out=tmp_path / "temporal", hyperparams=temporal, **common)
    changes = {k: _action_change(tmp_path / k) for k in ("plain", "smooth", "temporal")}
    assert changes["temporal"] < 0.5 * changes["plain"], changes
    assert changes["smooth"] < changes["plain"], changes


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
        ("ppo", {"ent_coef": 1e-4, "smoothness": {"temporal": -2}}, r"temporal = -2.0 must"),
        ("ppo", {"ent_coef": 1e-4, "smoothness": 3}, r"must be a mapping"),
        ("ppo", {"ent_coef": 1e-4, "smoothness": {"coef": "x"}}, r"coef = 'x' must be a num"),
    ],
)
def test_bad_smoothness_settings_are_clear_errors(
    algo: str, entry: dict[str, Any], match: str
) -> None:
    with pytest.raises(ConfigError, match=match):
        lint_entry(algo, "AIFM/Heading-v0", entry)
