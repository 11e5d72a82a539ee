"""Pickling mid-episode continues bit for bit; the true state is readable."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np


def test_pickle_round_trip_mid_episode(env_id: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=11)
    rng = np.random.default_rng(0)
    for _ in range(37):
        env.step(rng.uniform(-1, 1, 2).astype(np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(25):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        o1, r1, t1, u1, _ = env.step(a)
        o2, r2, t2, u2, _ = clone.step(a)
        assert o1.tobytes() == o2.tobytes() and r1 == r2 and (t1, u1) == (t2, u2)


def test_pickle_after_an_unseeded_reset() -> None:
    env = gym.make("AIFM/Cruise-v0", max_episode_steps=5)
    env.reset(seed=3)
    for _ in range(5):
        env.step(np.zeros(2, dtype=np.float32))
    env.reset()  # continues the stream
    env.step(np.array([0.1, 0.2], dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    a = np.array([-0.3, 0.1], dtype=np.float32)
    assert env.step(a)[0].tobytes() == clone.step(a)[0].tobytes()


def test_state_has_units_and_moves() -> None:
    env = gym.make("AIFM/Heading-v0")
    env.reset(seed=0)
    s0 = env.unwrapped.state()
    for key in (
        "position_m",
        "velocity_m_s",
        "airspeed_m_s",
        "roll_rad",
        "heading_rad",
        "crank_angle_rad",
        "frequency_hz",
        "offset_m",
        "current_a",
        "energy_j",
        "target_heading_rad",
        "target_altitude_m",
    ):
        assert key in s0, key
    assert abs(s0["airspeed_m_s"] - 5.0) < 0.6
    assert abs(s0["position_m"][2] - 20.0) < 1e-9
    for _ in range(50):
        env.step(np.array([0.0, 0.26], dtype=np.float32))
    s1 = env.unwrapped.state()
    dist = np.hypot(
        s1["position_m"][0] - s0["position_m"][0], s1["position_m"][1] - s0["position_m"][1]
    )
    assert 4.0 < dist < 6.0  # ~5 m/s for 1 s
    assert s1["energy_j"] > 0.2  # ~0.34 W for 1 s
