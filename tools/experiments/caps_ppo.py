"""Experiment (issue 17, not a shipped trainer): PPO with gSDE on an aifm id plus a CAPS-style
spatial smoothness loss (Mysore et al., "Regularizing action policies for smooth control with
reinforcement learning", ICRA 2021): λ · E‖μ(s) − μ(s + σ·N(0, 1))‖² on the policy's mean
action μ, with s the VecNormalize-d observation.

The term is added to PPO's loss without changing stable-baselines3: the policy's
``evaluate_actions`` returns ``entropy − (λ / ent_coef) · L_s``, and PPO adds
``−ent_coef · mean(entropy)`` to its loss, i.e. ``+λ · mean(L_s)``. The other settings are the
shipped ``AIFM/Heading-v1`` entry of ``training_configs/ppo.yml``. Measured on Heading-v1, seed 0,
100 held-out seeds (docs/training.md, "Measured results, v1"): λ = 1: 90 % success, action
change 0.22; λ = 10: 88 %, 0.039 (without the term: 93 %, 0.54).

    python tools/experiments/caps_ppo.py --lam 10 --sigma 0.2 --out runs/caps10
    python tools/experiments/caps_ppo.py --evaluate runs/caps10
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from aifm.sb3 import AifmVecEnv
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

ENT_COEF = 1e-4
SETTINGS = {"lam": 10.0, "sigma": 0.2}


class CapsPolicy(ActorCriticPolicy):
    """ActorCriticPolicy whose entropy carries the CAPS spatial term (see the module doc)."""

    def evaluate_actions(self, obs: th.Tensor, actions: th.Tensor) -> Any:
        values, log_prob, entropy = super().evaluate_actions(obs, actions)
        mu = self.get_distribution(obs).distribution.mean
        noisy = obs + SETTINGS["sigma"] * th.randn_like(obs)
        mu2 = self.get_distribution(noisy).distribution.mean
        smooth = ((mu - mu2) ** 2).sum(dim=1)
        return values, log_prob, entropy - (SETTINGS["lam"] / ENT_COEF) * smooth


def train(env_id: str, out: Path, seed: int, steps: int) -> None:
    venv = VecNormalize(
        VecMonitor(AifmVecEnv(env_id, n_envs=16, num_threads=1, seed=seed)), gamma=0.995
    )
    model = PPO(
        CapsPolicy,
        venv,
        n_steps=256,
        batch_size=512,
        n_epochs=10,
        gamma=0.995,
        gae_lambda=0.95,
        learning_rate=lambda f: 3e-4 * f,
        clip_range=0.2,
        ent_coef=ENT_COEF,
        vf_coef=0.5,
        max_grad_norm=0.5,
        use_sde=True,
        sde_sample_freq=4,
        seed=seed,
        device="cpu",
        verbose=0,
        policy_kwargs={"log_std_init": -2.0, "net_arch": [64, 64], "activation_fn": th.nn.Tanh},
    )
    model.learn(steps)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model.zip")
    venv.save(str(out / "vecnormalize.pkl"))


def evaluate(env_id: str, run: Path, episodes: int = 100) -> None:
    """Held-out seeds 1 000 000..: success, mean |Δa| per step and energy of the last model."""
    base = AifmVecEnv(env_id, n_envs=episodes, num_threads=1, seed=1_000_000)
    vn = VecNormalize.load(str(run / "vecnormalize.pkl"), base)
    vn.training, vn.norm_reward = False, False
    model = PPO.load(run / "model.zip", device="cpu", custom_objects={"policy_class": CapsPolicy})
    obs = vn.reset()
    active = np.ones(episodes, bool)
    success, energy = np.zeros(episodes, bool), np.zeros(episodes)
    change, steps = np.zeros(episodes), np.zeros(episodes)
    prev = None
    while active.any():
        a, _ = model.predict(obs, deterministic=True)
        a = np.clip(a, -1, 1)
        if prev is not None:
            change += active * 0.5 * np.abs(a - prev).sum(axis=1)
            steps += active
        prev = a
        obs, _, done, info = vn.step(a)
        for i in np.where(done & active)[0]:
            success[i] = info[i].get("is_success", False)
            energy[i] = info[i].get("energy_used_j", np.nan)
        active &= ~done
    print(
        f"{run}: success {success.mean() * 100:.0f} %, mean_abs_action_change "
        f"{np.mean(change / np.maximum(steps, 1)):.4f}, energy {np.nanmean(energy):.2f} J"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="AIFM/Heading-v1")
    p.add_argument("--lam", type=float, default=SETTINGS["lam"])
    p.add_argument("--sigma", type=float, default=SETTINGS["sigma"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--out", type=Path, default=Path("runs/caps"))
    p.add_argument("--evaluate", type=Path, default=None, help="evaluate this run folder")
    a = p.parse_args()
    SETTINGS.update(lam=a.lam, sigma=a.sigma)
    if a.evaluate is not None:
        evaluate(a.env, a.evaluate)
    else:
        train(a.env, a.out, a.seed, a.steps)


if __name__ == "__main__":
    main()
