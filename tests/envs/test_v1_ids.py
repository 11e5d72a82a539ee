"""The v1 ids (issue 17): declared once in the core, registered, checked by Gymnasium's and
SB3's env checkers, observing through the onboard sensors (no air-velocity vector), with
``observation="state"`` giving the v0 true-state layout; the version reaches every entry
point (gymnasium.make, AifmEnv, the native vector env, the SB3 VecEnv, default_config).
About 45 s on the loaded 2-core machine (10 env constructions and checker runs; the suite's
new ids, issue 19, run the same checks)."""

from __future__ import annotations

import warnings

import aifm
import gymnasium as gym
import numpy as np
import pytest
from aifm import _core
from aifm.envs.registry import ENV_SPECS, LATEST_IDS, default_config, version_of
from aifm.sb3 import AifmVecEnv
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

V1_IDS = [i for i, s in ENV_SPECS.items() if s["version"] == 1]


def test_the_registry_is_the_cores_table_with_v0_and_v1_of_every_task() -> None:
    assert [s["id"] for s in _core.env_specs()] == list(ENV_SPECS)
    assert sorted(V1_IDS) == [
        "AIFM/Altitude-v1",
        "AIFM/Cruise-v1",
        "AIFM/Gust-v1",
        "AIFM/Heading-v1",
        "AIFM/Recovery-v1",
        "AIFM/Tethered-v1",
        "AIFM/Waypoints-v1",
    ]
    first = {
        "tethered": 0,
        "cruise": 0,
        "heading": 0,
        "altitude": 1,
        "gust": 1,
        "recovery": 1,
        "waypoints": 1,
    }
    assert aifm.ENV_IDS == {t: f"AIFM/{t.capitalize()}-v{first[t]}" for t in aifm.TASKS}
    assert LATEST_IDS["heading"] == "AIFM/Heading-v1"
    assert version_of("gust") == 1
    for env_id, spec in ENV_SPECS.items():
        assert gym.spec(env_id).max_episode_steps == spec["max_episode_steps"]
        assert version_of(env_id) == spec["version"]
    assert version_of("heading") == 0


@pytest.mark.parametrize("env_id", V1_IDS)
def test_v1_ids_pass_the_gymnasium_and_sb3_env_checkers(env_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(gym.make(env_id).unwrapped, skip_render_check=True)
        sb3_check_env(gym.make(env_id), warn=True)


@pytest.mark.parametrize("task", ["cruise", "heading"])
def test_free_flight_v1_observes_the_onboard_sensors_and_state_keeps_the_v0_layout(
    task: str,
) -> None:
    v1 = gym.make(LATEST_IDS[task]).unwrapped
    v0 = gym.make(aifm.ENV_IDS[task]).unwrapped
    names = [f["name"] for f in v1.obs_fields]
    assert v1.config["version"] == 1 and v1.config["observation"] == "sensors"
    assert "air_u" not in names and {"accel_z", "motor_current", "battery_voltage"} <= set(names)
    assert all({"unit", "sigma", "description"} <= set(f) for f in v1.obs_fields)
    state = gym.make(LATEST_IDS[task], observation="state").unwrapped
    assert state.obs_fields == v0.obs_fields
    assert default_config(LATEST_IDS[task]) == v1.config
    # the observation carries readings, not the truth: roll differs from the true roll
    obs, _ = v1.reset(seed=5)
    for _ in range(50):
        obs, *_ = v1.step(np.array([0.0, 0.1], dtype=np.float32))
    i = names.index("accel_z")
    assert 5.0 < obs[i] < 15.0
    true_roll = v1.state()["roll_rad"] if "roll_rad" in v1.state() else None
    if true_roll is not None:
        assert obs[names.index("roll")] != np.float32(true_roll)


def test_the_version_reaches_the_vector_envs() -> None:
    single = gym.make("AIFM/Heading-v1").unwrapped
    venv = gym.make_vec("AIFM/Heading-v1", num_envs=2, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=[1, 2])
    assert obs.shape == (2, len(single.obs_fields))
    vec = AifmVecEnv("AIFM/Heading-v1", n_envs=2, seed=1)
    assert vec.observation_space.shape == (len(single.obs_fields),)
    assert vec.spec is not None and vec.spec.id == "AIFM/Heading-v1"
    a, b = single.reset(seed=1)[0], venv.reset(seed=[1, 2])[0][0]
    np.testing.assert_array_equal(a, b)
    venv.close()
    vec.close()


def test_the_cli_help_lists_every_registered_id() -> None:
    from aifm.cli import build_parser

    for command in ("train", "evaluate"):
        sub = build_parser()._subparsers._group_actions[0].choices[command]  # type: ignore[union-attr]
        env_help = next(a.help for a in sub._actions if "--env" in a.option_strings)
        assert all(env_id in str(env_help) for env_id in ENV_SPECS), (command, env_help)
