"""The task suite's tasks (issue 19: Altitude-v1, Gust-v1, Recovery-v1, Waypoints-v1) and the robust
evaluation setting through the Python entry points: ``setting="robust"`` on every id reaches
the single env, the native vector env and ``aifm evaluate``; the new ids step bit-identically
in the single and the native vector env; reward = sum of the terms; the metrics and targets
come as the other tasks'. About 15 s on the loaded 2-core machine."""

from __future__ import annotations

from pathlib import Path

import aifm
import gymnasium as gym
import numpy as np
import pytest
from aifm import ConfigError
from aifm.envs.registry import ENV_SPECS, SETTINGS
from aifm.envs.vector import AifmVectorEnv
from aifm.evaluation.evaluate import evaluate

NEW_IDS = ["AIFM/Altitude-v1", "AIFM/Gust-v1", "AIFM/Recovery-v1", "AIFM/Waypoints-v1"]


def test_the_suites_ids_are_registered_with_the_cores_time_limits() -> None:
    limits = {
        "AIFM/Altitude-v1": 1500,
        "AIFM/Gust-v1": 1000,
        "AIFM/Recovery-v1": 300,
        "AIFM/Waypoints-v1": 3000,
    }
    for env_id, steps in limits.items():
        assert ENV_SPECS[env_id] == {
            "task": env_id[5:-3].lower(),
            "version": 1,
            "max_episode_steps": steps,
        }
        assert gym.spec(env_id).max_episode_steps == steps
    assert SETTINGS == ("default", "robust")


@pytest.mark.parametrize("env_id", [*NEW_IDS, "AIFM/Heading-v1", "AIFM/Tethered-v0"])
def test_setting_robust_is_one_option_on_every_id(env_id: str) -> None:
    d = gym.make(env_id).unwrapped.config
    r = gym.make(env_id, setting="robust").unwrapped.config
    assert d["setting"] == "default" and r["setting"] == "robust"
    assert not d["randomization"]["enabled"] and r["randomization"]["enabled"]
    if d["task"] != "tethered":
        assert r["wind"]["turbulence"] in ("moderate", "severe")
    venv = AifmVectorEnv(env_id, num_envs=2, setting="robust")
    assert venv.config == r
    venv.close()


def test_a_bad_setting_is_a_config_error_naming_it() -> None:
    with pytest.raises(ConfigError, match="setting"):
        gym.make("AIFM/Gust-v1", setting="hard")


@pytest.mark.parametrize("env_id", NEW_IDS)
def test_single_and_native_vector_env_are_bit_identical(env_id: str) -> None:
    cfg = {"max_episode_steps": 40}
    single = aifm.AifmEnv(env_id, config=cfg)
    venv = AifmVectorEnv(env_id, num_envs=2, config=cfg)
    o1, i1 = single.reset(seed=7)
    o2, _ = venv.reset(seed=[7, 8])
    assert o1.tobytes() == o2[0].tobytes()
    assert any(k.startswith("target_") for k in i1)
    rng = np.random.default_rng(0)
    for t in range(40):
        a = rng.uniform(-1, 1, size=(2, 2)).astype(np.float32)
        o1, r1, te1, tr1, i1 = single.step(a[0])
        o2, r2, te2, tr2, _ = venv.step(a)
        assert o1.tobytes() == o2[0].tobytes(), t
        assert np.float64(r1).tobytes() == np.float64(r2[0]).tobytes(), t
        assert (te1, tr1) == (bool(te2[0]), bool(tr2[0]))
        terms = sum(i1[f"reward_{n}"] for n in single.reward_terms)
        assert terms == pytest.approx(r1, abs=1e-12)
        if te1 or tr1:
            assert set(single.metric_names) <= set(i1) and "is_success" in i1
            break
    venv.close()


def test_evaluate_setting_robust_runs_the_baseline_in_it(tmp_path: Path) -> None:
    rep = evaluate(controller="pid", env_id="AIFM/Gust-v1", episodes=2, setting="robust",
                   env_kwargs={"max_episode_steps": 30}, out=tmp_path, plots=False,
                   video=False)  # fmt: skip
    assert rep["setting"] == "robust" and rep["env_kwargs"]["setting"] == "robust"
    with pytest.raises(ConfigError, match="setting"):
        evaluate(controller="pid", env_id="AIFM/Gust-v1", episodes=1, setting="hard")


def test_waypoints_gates_option_places_the_gates_and_bad_gates_are_refused_by_name() -> None:
    env = gym.make("AIFM/Waypoints-v1")
    gates = [[20.0, 0.0, 0.0], [40.0, 0.0, 2.0], [60.0, 0.0, 0.0], [80.0, 0.0, 0.0]]
    _, info = env.reset(seed=3, options={"initial_heading": 0.0, "gates": gates})
    # the first gate straight ahead on the start heading, at the start altitude
    assert abs(info["target_bearing_rad"]) < 0.05
    assert info["target_altitude_m"] == pytest.approx(env.unwrapped.config["start_altitude"])
    obs, _ = env.reset(seed=3, options={"initial_heading": 0.0, "gates": gates})
    names = [f["name"] for f in env.unwrapped.obs_fields]
    assert obs[names.index("gates_left")] == 4
    assert 15.0 < obs[names.index("gate_distance")] < 25.0  # 20 m, off by the GNSS error
    for bad, match in [
        ([[1.0, 2.0, 3.0]], "shape"),
        ([[float("nan"), 0.0, 0.0]] * 4, "finite"),
        ("far", "gates"),
        ([[0.0, 0.0, -50.0]] * 4, "gates"),
    ]:
        with pytest.raises(ConfigError, match=match):
            env.reset(seed=3, options={"gates": bad})
    with pytest.raises(ConfigError, match="waypoints"):
        gym.make("AIFM/Heading-v1").reset(seed=0, options={"gates": gates})
