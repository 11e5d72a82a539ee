"""A stable-baselines3 PPO smoke run through make_vec_env, and the baseline controller."""

from __future__ import annotations

import aifm
import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env


def test_ppo_trains_a_few_thousand_steps() -> None:
    venv = make_vec_env("AIFM/Heading-v0", n_envs=2, seed=0)
    model = PPO(
        "MlpPolicy", venv, n_steps=256, batch_size=128, n_epochs=2, seed=0, verbose=0, device="cpu"
    )
    model.learn(total_timesteps=2048)
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (2, 2)
    assert np.all(np.abs(action) <= 1.0)


def test_baseline_controller_flies_the_heading_task() -> None:
    env = gym.make("AIFM/Heading-v0")
    ctl = aifm.Baseline(env)
    wins = 0
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        ctl.reset()
        while True:
            obs, _, term, trunc, info = env.step(ctl.act(obs))
            if term or trunc:
                wins += bool(info["is_success"])
                assert abs(info["final_heading_error_deg"]) < 10
                break
    assert wins == 3
