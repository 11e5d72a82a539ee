"""Same seed and actions give the same bits; different seeds differ; rewards add up."""

from __future__ import annotations

import gymnasium as gym
import numpy as np


def rollout(env_id: str, seed: int, n: int = 120, **kw: object) -> tuple[np.ndarray, np.ndarray]:
    env = gym.make(env_id, **kw)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(1234)
    o, r = [obs], []
    for _ in range(n):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        obs, rew, term, trunc, _info = env.step(a)
        o.append(obs)
        r.append(rew)
        if term or trunc:
            obs, _ = env.reset()
            o.append(obs)
    return np.array(o), np.array(r)


def test_same_seed_same_bits(env_id: str) -> None:
    o1, r1 = rollout(env_id, 7)
    o2, r2 = rollout(env_id, 7)
    assert o1.tobytes() == o2.tobytes()
    assert r1.tobytes() == r2.tobytes()


def test_different_seeds_differ(env_id: str) -> None:
    o1, _ = rollout(env_id, 7, n=20)
    o2, _ = rollout(env_id, 8, n=20)
    assert o1.tobytes() != o2.tobytes()


def test_same_seed_same_bits_with_realism_on() -> None:
    kw = dict(
        sensors={"noise_scale": 1.0, "bias_scale": 1.0, "delay_steps": 2},
        actuator_delay_steps=1,
        randomization={"enabled": True},
        wind={"turbulence": "moderate"},
    )
    o1, r1 = rollout("AIFM/Cruise-v0", 5, **kw)
    o2, r2 = rollout("AIFM/Cruise-v0", 5, **kw)
    assert o1.tobytes() == o2.tobytes() and r1.tobytes() == r2.tobytes()
    o3, _ = rollout("AIFM/Cruise-v0", 5)
    assert o1.tobytes() != o3.tobytes()


def test_reward_is_the_sum_of_its_terms(env_id: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=2)
    base = env.unwrapped
    for _ in range(50):
        _, rew, term, trunc, info = env.step(env.action_space.sample())
        terms = [info[f"reward_{t}"] for t in base.reward_terms]
        assert rew == sum(terms)
        assert all(0.0 <= t <= 1.0 for t in terms)
        assert 0.0 <= rew <= 1.0
        if term or trunc:
            break


def test_episode_end_reports_success_and_metrics(env_id: str) -> None:
    env = gym.make(env_id, config={"max_episode_steps": 30})
    env.reset(seed=0)
    steps = 0
    for _ in range(30):
        _, _, term, trunc, info = env.step(np.zeros(2, dtype=np.float32))
        steps += 1
        if term or trunc:
            break
    assert steps == 30 and trunc and not term
    assert "is_success" in info
    for name in env.unwrapped.metric_names:
        assert np.isfinite(info[name]), name
