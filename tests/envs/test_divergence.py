"""Physics that blows up ends the episode with ``info["diverged"]``, never a NaN: through
``AifmEnv``, the native vector env (which then autoresets) and SB3's VecEnv adapter."""

from __future__ import annotations

from typing import Any

import aifm
import numpy as np
import pytest
from aifm.envs.vector import AifmVectorEnv
from aifm.sb3 import AifmVecEnv

# what makes each task diverge within a few control steps (as env-core/tests/env_api.rs):
# a 10 km/s vertical gust from t = 0.1 s in free flight, a 100 V battery on the tethered bed
BLOW_UP: dict[str, dict[str, Any]] = {
    "heading": {
        "config": {
            "wind": {"gusts": [{"start_s": 0.1, "duration_s": 0.2, "amplitude_w": [0.0, 0.0, 1e4]}]}
        }
    },
    "cruise": {
        "config": {
            "wind": {"gusts": [{"start_s": 0.1, "duration_s": 0.2, "amplitude_w": [0.0, 0.0, 1e4]}]}
        }
    },
    "tethered": {"params": {"motor": {"battery_ocv": "constant", "battery_voltage": 100.0}}},
}
FULL = np.array([0.0, 1.0], dtype=np.float32)


@pytest.mark.parametrize("task", sorted(BLOW_UP))
def test_single_env_divergence_is_a_flag_with_finite_numbers(task: str) -> None:
    env = aifm.AifmEnv(task, **BLOW_UP[task])
    obs, _ = env.reset(seed=4)
    prev = obs
    for k in range(1, 201):
        obs, reward, terminated, truncated, info = env.step(FULL)
        assert np.isfinite(obs).all() and np.isfinite(reward), f"step {k}"
        assert env.observation_space.contains(obs), f"step {k}: {obs}"
        if terminated or truncated:
            break
        prev = obs
    else:
        pytest.fail("no divergence within 200 steps")
    assert info["diverged"] and terminated and not truncated and not info["is_success"]
    assert obs.tobytes() == prev.tobytes()  # the last finite observation, repeated
    assert not any(isinstance(v, float) and np.isnan(v) for v in info.values()), info
    with pytest.raises(aifm.ResetNeeded):
        env.step(FULL)
    obs, _ = env.reset(seed=4)  # and it recovers
    assert np.isfinite(obs).all()
    env.step(FULL)


@pytest.mark.parametrize("task", ["heading", "tethered"])
def test_vector_envs_flag_divergence_and_autoreset(task: str) -> None:
    n = 3
    venv = AifmVectorEnv(task, num_envs=n, **BLOW_UP[task])
    venv.reset(seed=4)
    actions = np.tile(FULL, (n, 1))
    for _ in range(200):
        obs, rew, term, _trunc, info = venv.step(actions)
        assert np.isfinite(obs).all() and np.isfinite(rew).all()
        if term.any():
            break
    assert info["_diverged"].all() and info["diverged"].all() and term.all()
    obs, rew, term, _, _ = venv.step(actions)  # next-step autoreset: finite reset obs
    assert np.isfinite(obs).all() and (rew == 0).all() and not term.any()
    venv.close()

    sb3 = AifmVecEnv(task, n_envs=n, seed=4, env_kwargs=BLOW_UP[task])
    sb3.reset()
    for _ in range(200):
        obs, rew, done, infos = sb3.step(actions)
        assert np.isfinite(obs).all() and np.isfinite(rew).all()
        if done.any():
            break
    assert done.all() and all(i["diverged"] for i in infos)
    assert all(np.isfinite(i["terminal_observation"]).all() for i in infos)
    assert not any(i["TimeLimit.truncated"] for i in infos)
    sb3.close()
