"""Gymnasium's and stable-baselines3's environment checkers pass with no warnings."""

from __future__ import annotations

import warnings

import gymnasium as gym
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env


def test_gymnasium_check_env_passes_without_warnings(env_id: str) -> None:
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped, skip_render_check=True)


def test_sb3_check_env_passes_without_warnings(env_id: str) -> None:
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)


def test_make_without_import_uses_module_prefix() -> None:
    env = gym.make("aifm:AIFM/Heading-v0")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (23,)
    assert env.spec is not None and env.spec.max_episode_steps == 1000


def test_spaces_match_the_layout(env_id: str) -> None:
    env = gym.make(env_id)
    base = env.unwrapped
    n = len(base.obs_fields)
    assert env.observation_space.shape == (n,)
    assert env.action_space.shape == (2,)
    assert env.observation_space.dtype.name == "float32"
    for _ in range(3):
        obs, *_ = env.step(env.action_space.sample()) if _ else env.reset(seed=3)
        assert env.observation_space.contains(obs)
