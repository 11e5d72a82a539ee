"""Fixes of an API review: time limits through ``gymnasium.make``, argument checks, env ids,
closed envs, the baseline controller, overflowing actions, render rate and stale builds."""

from __future__ import annotations

import os
import pickle
import warnings
from typing import Any

import aifm
import gymnasium as gym
import numpy as np
import pytest
from aifm.envs.vector import AifmVectorEnv
from aifm.sb3 import AifmVecEnv

N = 7  # a short time limit


def _run_to_end(env: gym.Env, seed: int = 3) -> tuple[int, bool, dict[str, Any]]:
    env.reset(seed=seed)
    a = np.array([0.1, 0.0], dtype=np.float32)
    for t in range(1, 10_000):
        _, _, term, trunc, info = env.step(a)
        if term or trunc:
            return t, bool(trunc), info
    raise AssertionError("no episode end")


# --------------------------------------------------------------- 1. make(max_episode_steps)
def test_make_max_episode_steps_equals_config_max_episode_steps(env_id: str) -> None:
    by_make = gym.make(env_id, max_episode_steps=N)
    by_config = gym.make(env_id, config={"max_episode_steps": N})
    assert by_make.spec is not None and by_make.spec.max_episode_steps == N
    assert by_config.spec is not None and by_config.spec.max_episode_steps == N
    assert by_make.unwrapped.config["max_episode_steps"] == N
    t1, tr1, i1 = _run_to_end(by_make)
    t2, tr2, i2 = _run_to_end(by_config)
    assert (t1, tr1) == (t2, tr2) == (N, True)
    assert "is_success" in i1 and set(by_make.unwrapped.metric_names) <= set(i1)
    assert i1 == i2


def test_the_registered_wrapper_is_outside_time_limit() -> None:
    env = gym.make("AIFM/Heading-v0")
    assert isinstance(env, aifm.envs.SyncTimeLimit)
    assert isinstance(env.env, gym.wrappers.TimeLimit)
    assert env.spec is not None and env.spec.max_episode_steps == 1000
    # -1: no TimeLimit, the core's own limit applies
    free = gym.make("AIFM/Heading-v0", max_episode_steps=-1, config={"max_episode_steps": N})
    assert _run_to_end(free)[:2] == (N, True)


def test_make_vec_paths_honour_max_episode_steps() -> None:
    native = gym.make_vec("AIFM/Cruise-v0", num_envs=2, max_episode_steps=N)
    assert isinstance(native.unwrapped, AifmVectorEnv)
    sync = gym.make_vec(
        "AIFM/Cruise-v0", num_envs=2, vectorization_mode="sync", max_episode_steps=N
    )
    for venv in (native, sync):
        venv.reset(seed=0)
        for t in range(1, N + 1):
            _, _, term, trunc, info = venv.step(np.zeros((2, 2), dtype=np.float32))
            assert trunc.all() == (t == N) and not term.any()
        assert info["_is_success"].all(), type(venv.unwrapped).__name__


def test_make_vec_async_equals_native_and_sync_bit_for_bit() -> None:
    """The registered wrapper also travels to AsyncVectorEnv's worker processes: the three
    make_vec paths give the same bits, rewards, time limit and success flags."""
    kw: dict[str, Any] = {"num_envs": 2, "max_episode_steps": N}
    paths = {
        "native": gym.make_vec("AIFM/Heading-v0", **kw),
        "sync": gym.make_vec("AIFM/Heading-v0", vectorization_mode="sync", **kw),
        "async": gym.make_vec("AIFM/Heading-v0", vectorization_mode="async", **kw),
    }
    assert type(paths["async"]).__name__ == "AsyncVectorEnv"
    a = np.array([[0.3, 0.6], [-0.2, 0.7]], dtype=np.float32)
    runs: dict[str, list[Any]] = {}
    try:
        for name, venv in paths.items():
            obs, _ = venv.reset(seed=11)
            trace = [obs.tobytes()]
            for _ in range(N):
                obs, rew, term, trunc, info = venv.step(a)
                trace += [obs.tobytes(), rew.tobytes(), term.tolist(), trunc.tolist()]
            trace.append(info["_is_success"].tolist())
            runs[name] = trace
    finally:
        for venv in paths.values():
            venv.close()
    assert runs["native"][-2] == [True, True]  # truncated at N
    assert runs["sync"] == runs["native"]
    assert runs["async"] == runs["native"]


def test_sb3_make_vec_env_honours_max_episode_steps() -> None:
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env("AIFM/Cruise-v0", n_envs=2, env_kwargs={"max_episode_steps": N})
    ours = AifmVecEnv("AIFM/Cruise-v0", n_envs=2, env_kwargs={"max_episode_steps": N})
    for v in (venv, ours):
        v.reset()
        for t in range(1, N + 1):
            _, _, done, infos = v.step(np.zeros((2, 2), dtype=np.float32))
            assert done.all() == (t == N)
        assert all("is_success" in i and i["TimeLimit.truncated"] for i in infos)


def test_check_env_and_pickling_with_make_max_episode_steps() -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make("AIFM/Heading-v0", max_episode_steps=N)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    env = gym.make("AIFM/Heading-v0", max_episode_steps=N)
    env.reset(seed=4)
    env.step(np.array([0.2, 0.1], dtype=np.float32))
    copy = pickle.loads(pickle.dumps(env))
    assert copy.unwrapped.config["max_episode_steps"] == N
    a = np.array([-0.3, 0.4], dtype=np.float32)
    for _ in range(N - 1):
        r1, r2 = env.step(a), copy.step(a)
        assert r1[0].tobytes() == r2[0].tobytes() and r1[1:] == r2[1:]
    assert r1[3] and "is_success" in r1[4]
    # the spec recreates the same env, and make_vec refuses nothing
    again = gym.make(env.spec)
    assert again.unwrapped.config["max_episode_steps"] == N


# ------------------------------------------------------------------------ 2. argument types
@pytest.mark.parametrize("seed", [2**64, -1, True, 1.5])
def test_bad_seed_is_a_config_error_and_changes_nothing(seed: Any) -> None:
    env = aifm.AifmEnv("cruise")
    env.reset(seed=1)
    before = env.state()
    with pytest.raises(aifm.ConfigError, match=r"seed .*0\.\.=18446744073709551615"):
        env.reset(seed=seed)
    assert env.state() == before
    env.reset(seed=2**64 - 1)  # the largest seed works


def test_default_threads_follow_the_work_per_thread() -> None:
    """0 (the default) used every core: 16 heading envs on two threads stepped at 0.61× the
    speed of one (a pool hand-off costs more than 8 envs of work)."""
    two = min(2, os.cpu_count() or 1)
    for task, n, threads in [("heading", 16, 1), ("heading", 64, two), ("cruise", 31, 1),
                             ("tethered", 64, 1), ("tethered", 256, two)]:  # fmt: skip
        venv = AifmVectorEnv(task, num_envs=n)
        assert venv.num_threads == threads, (task, n)
        venv.close()
        assert AifmVecEnv(task, n_envs=n).num_threads == threads
    assert AifmVectorEnv("heading", num_envs=16, num_threads=2).num_threads == 2  # as asked


def test_vector_int_arguments_are_checked_up_front() -> None:
    with pytest.raises(aifm.ConfigError, match=r"num_threads = -1 must be in 0\.\.="):
        AifmVectorEnv("cruise", num_envs=2, num_threads=-1)
    with pytest.raises(aifm.ConfigError, match="num_threads"):
        AifmVectorEnv("cruise", num_envs=2, num_threads=4 * (os.cpu_count() or 1) + 1)
    with pytest.raises(aifm.ConfigError, match="num_envs"):
        AifmVectorEnv("cruise", num_envs=True)
    with pytest.raises(aifm.ConfigError, match="num_envs"):
        AifmVectorEnv("cruise", num_envs=2**70)
    venv = AifmVectorEnv("cruise", num_envs=np.int64(3), num_threads=np.int32(8))
    assert venv.num_envs == 3 and venv.num_threads == 3  # capped at one thread per env
    venv.reset(seed=np.uint64(5))
    with pytest.raises(aifm.ConfigError, match=r"env index i = -1 must be in 0\.\.=2"):
        venv.state(-1)
    with pytest.raises(aifm.ConfigError, match="env index"):
        venv.state(3)
    assert venv.state(np.int64(2))["time_s"] == 0.0
    with pytest.raises(aifm.ConfigError, match="seed"):
        venv.reset(seed=2**64 - 2)  # env 2 would get 2**64


def test_sb3_vecenv_int_arguments_are_checked_in_the_constructor() -> None:
    with pytest.raises(aifm.ConfigError, match=r"seed = -5 must be in 0\.\.="):
        AifmVecEnv("cruise", n_envs=2, seed=-5)
    with pytest.raises(aifm.ConfigError, match="num_threads"):
        AifmVecEnv("cruise", n_envs=2, num_threads=-1)
    with pytest.raises(aifm.ConfigError, match="n_envs"):
        AifmVecEnv("cruise", n_envs=0)
    v = AifmVecEnv("cruise", n_envs=np.int64(2), seed=np.int64(3))
    assert v.num_envs == 2 and v.seed(7) == [7, 8]
    with pytest.raises(aifm.ConfigError, match="seed"):
        v.seed(-1)
    with pytest.raises(aifm.ConfigError, match="env index"):
        v.state(-1)


def test_numpy_numbers_are_accepted_and_bools_refused() -> None:
    env = aifm.AifmEnv("heading", max_episode_steps=np.int64(30), trim_airspeed=np.float32(5.0))
    assert env.config["max_episode_steps"] == 30
    _, info = env.reset(seed=0, options={"target_heading": np.float32(0.5), "initial_heading": 0})
    assert info["target_heading_rad"] == pytest.approx(0.5, abs=1e-7)
    for bad in (True, np.bool_(False), "1", np.nan):
        with pytest.raises(aifm.ConfigError, match="target_heading .* finite number"):
            env.reset(options={"target_heading": bad})


# ------------------------------------------------------------------------- 3. ids and tasks
def test_env_ids_and_task_names_are_accepted_everywhere() -> None:
    assert aifm.default_config("AIFM/Heading-v0") == aifm.default_config("heading")
    assert AifmVectorEnv("AIFM/Heading-v0", num_envs=1).task == "heading"
    assert AifmVectorEnv("aifm:AIFM/Cruise-v0", num_envs=1).task == "cruise"
    assert aifm.AifmEnv("AIFM/Tethered-v0").task == "tethered"
    assert AifmVecEnv("heading").task == "heading"
    for make in (aifm.default_config, aifm.AifmEnv, AifmVectorEnv, AifmVecEnv):
        with pytest.raises(aifm.ConfigError, match=r"heading.*AIFM/Heading-v0"):
            make("AIFM/Hover-v0")


# ------------------------------------------------------------------------------- 4. closed
def test_step_and_reset_after_close_raise() -> None:
    env = aifm.AifmEnv("cruise")
    env.reset(seed=0)
    env.close()
    env.close()
    with pytest.raises(aifm.ConfigError, match="is closed"):
        env.step(np.zeros(2, dtype=np.float32))
    with pytest.raises(aifm.ConfigError, match="is closed"):
        env.reset()
    venv = AifmVectorEnv("cruise", num_envs=2)
    venv.reset(seed=0)
    venv.close()
    venv.close()
    with pytest.raises(aifm.ConfigError, match="is closed"):
        venv.step(np.zeros((2, 2), dtype=np.float32))
    with pytest.raises(aifm.ConfigError, match="is closed"):
        venv.reset()
    sb3 = AifmVecEnv("cruise", n_envs=2)
    sb3.reset()
    sb3.close()
    sb3.close()
    with pytest.raises(aifm.ConfigError, match="is closed"):
        sb3.step(np.zeros((2, 2), dtype=np.float32))
    with pytest.raises(aifm.ConfigError, match="is closed"):
        sb3.reset()


# ------------------------------------------------------------------------------ 5. Baseline
def test_baseline_errors_name_what_was_expected() -> None:
    with pytest.raises(aifm.ConfigError, match="single aifm.AifmEnv.*AifmVectorEnv"):
        aifm.Baseline(AifmVectorEnv("heading", num_envs=2))
    env = gym.make("AIFM/Heading-v0")
    ctl = aifm.Baseline(env)
    obs, _ = env.reset(seed=0)
    with pytest.raises(aifm.ConfigError, match=r"shape \(2, 23\) is not \(23,\)"):
        ctl.act(np.stack([obs, obs]))
    with pytest.raises(aifm.ConfigError, match=r"shape \(20,\) is not \(23,\)"):
        ctl.act(obs[:20])
    with pytest.raises(aifm.ConfigError, match="dtype"):
        ctl.act(np.array(["x"] * 23))
    a = ctl.act(obs)
    assert a.shape == (2,) and a.dtype == np.float32
    assert ctl.act(obs.astype(np.float64)).shape == (2,)


# ------------------------------------------------------------------ 6. overflowing actions
def test_huge_action_raises_without_numpy_warning() -> None:
    env = aifm.AifmEnv("cruise")
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(aifm.ActionError, match=r"action\[0\] = 1e\+300 does not fit"):
            env.step(np.array([1e300, 0.0]))
        with pytest.raises(aifm.ActionError, match=r"action\[1\] = -inf is not finite"):
            env.step(np.array([0.0, -np.inf]))
        venv = AifmVectorEnv("cruise", num_envs=2)
        venv.reset(seed=0)
        a = np.zeros((2, 2))
        a[1, 0] = -1e300
        with pytest.raises(aifm.ActionError, match=r"env 1 \(entry 0\) = -1e\+300"):
            venv.step(a)
    env.step(np.array([3.0e38, -3.0e38]))  # finite in float32: clipped, fine


# ----------------------------------------------------------------------------- 7. render fps
def test_render_fps_is_the_control_rate(env_id: str) -> None:
    env = gym.make(env_id)
    assert env.metadata["render_fps"] == 50
    assert env.unwrapped.metadata["render_fps"] == round(1 / env.unwrapped._core.control_dt)
    assert AifmVecEnv(env_id).metadata["render_fps"] == 50
    slow = aifm.AifmEnv(env_id, control_rate_hz=25)
    assert slow.metadata["render_fps"] == 25
    assert aifm.AifmEnv.metadata["render_fps"] == 50


# --------------------------------------------------------------------- 9. frames and targets
def test_target_heading_is_relative_and_reported_absolute() -> None:
    env = aifm.AifmEnv("heading")
    _, info = env.reset(seed=0, options={"initial_heading": 3.0, "target_heading": 0.5})
    s = env.state()
    assert s["heading_rad"] == pytest.approx(3.0, abs=0.1)
    # absolute: 3.5 rad wrapped to (-pi, pi]
    assert info["target_heading_rad"] == pytest.approx(3.5 - 2 * np.pi)
    assert s["position_m"][:2] == [0.0, 0.0]  # world origin below the start point
    assert "relative to the start heading" in aifm.AifmEnv.__doc__
    assert "not* turn with" in aifm.AifmEnv.state.__doc__
