"""Bad input raises a clear exception naming the problem and leaves the env unchanged."""

from __future__ import annotations

import aifm
import gymnasium as gym
import numpy as np
import pytest


@pytest.mark.parametrize(
    ("action", "match"),
    [
        (np.array([np.nan, 0.0], dtype=np.float32), "not finite"),
        (np.array([0.0, np.inf]), "not finite"),
        (np.zeros(3, dtype=np.float32), r"shape \(3,\)"),
        (np.zeros((1, 2), dtype=np.float32), r"shape \(1, 2\)"),
        (np.array(["a", "b"]), "dtype"),
        (np.array([None, None], dtype=object), "dtype"),
    ],
)
def test_bad_actions_raise_and_change_nothing(action: np.ndarray, match: str) -> None:
    env = gym.make("AIFM/Heading-v0")
    ref = gym.make("AIFM/Heading-v0")
    env.reset(seed=1)
    ref.reset(seed=1)
    a = np.array([0.3, -0.2], dtype=np.float32)
    env.step(a)
    ref.step(a)
    with pytest.raises(aifm.ActionError, match=match):
        env.step(action)
    o1, r1, *_ = env.step(a)
    o2, r2, *_ = ref.step(a)
    assert o1.tobytes() == o2.tobytes() and r1 == r2
    assert env.unwrapped.state() == ref.unwrapped.state()


def test_errors_derive_from_the_package_base_and_builtins() -> None:
    assert issubclass(aifm.ActionError, aifm.AifmError) and issubclass(aifm.ActionError, ValueError)
    assert issubclass(aifm.ConfigError, ValueError)
    assert issubclass(aifm.ResetNeeded, RuntimeError)


def test_step_before_reset_and_after_the_end() -> None:
    env = aifm.AifmEnv("tethered", max_episode_steps=3)
    with pytest.raises(aifm.ResetNeeded, match="reset"):
        env.step(np.zeros(2, dtype=np.float32))
    env.reset(seed=0)
    for _ in range(3):
        *_, trunc, _ = env.step(np.zeros(2, dtype=np.float32))
    assert trunc
    with pytest.raises(aifm.ResetNeeded):
        env.step(np.zeros(2, dtype=np.float32))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(foo=1), "foo"),
        (dict(params={"wing": {"beta_0": 1.0}}), r"params\.wing\.beta_0"),
        (dict(params={"mass": -1.0}), "mass"),
        (dict(params={"aero": {"rho": float("nan")}}), r"aero\.rho"),
        (dict(wind={"turbulence": "strong"}), "turbulence"),
        (dict(heading={"target_range_deg": 500}), "target_range_deg"),
        (dict(control_rate_hz=33.0), "control_rate_hz"),
        (dict(sensors={"delay_steps": 1000}), "delay_steps"),
        (dict(trim_airspeed=20.0), "trim_airspeed"),
        (dict(render_mode="ascii"), "render_mode"),
    ],
)
def test_bad_configuration_names_the_key(kwargs: dict, match: str) -> None:
    with pytest.raises(aifm.ConfigError, match=match):
        gym.make("AIFM/Heading-v0", **kwargs)


def test_unknown_task_and_bad_reset_options() -> None:
    with pytest.raises(aifm.ConfigError, match="hover"):
        aifm.AifmEnv("hover")
    env = aifm.AifmEnv("heading")
    with pytest.raises(aifm.ConfigError, match="altitude"):
        env.reset(seed=0, options={"altitude": 3.0})
    with pytest.raises(aifm.ConfigError, match="seed"):
        env.reset(seed=-4)


def test_parameter_file(tmp_path) -> None:
    f = tmp_path / "vehicle.toml"
    f.write_text("mass = 0.0155\n[motor]\nresistance = 2.2\n")
    env = aifm.AifmEnv("heading", params_file=f)
    assert env.config["params"]["mass"] == 0.0155
    assert env.config["params"]["motor"]["resistance"] == 2.2
    bad = tmp_path / "bad.toml"
    bad.write_text("[motor]\nresistanse = 2.2\n")
    with pytest.raises(aifm.ConfigError, match="resistanse"):
        aifm.AifmEnv("heading", params_file=bad)
    with pytest.raises(aifm.ConfigError, match="cannot read"):
        aifm.AifmEnv("heading", params_file=tmp_path / "missing.toml")
