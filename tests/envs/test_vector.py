"""Native vector env: Gymnasium semantics, bit-equality with single envs, SB3 adapter."""

from __future__ import annotations

import aifm
import gymnasium as gym
import numpy as np
import pytest
from aifm.envs.vector import AifmVectorEnv
from gymnasium.vector import AutoresetMode, SyncVectorEnv


def actions(n: int, t: int) -> np.ndarray:
    return np.random.default_rng(1000 + t).uniform(-1, 1, (n, 2)).astype(np.float32)


def test_make_vec_returns_the_native_vector_env() -> None:
    venv = gym.make_vec("AIFM/Heading-v0", num_envs=3)
    assert isinstance(venv.unwrapped, AifmVectorEnv)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, 23) and obs.dtype == np.float32
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("task", ["cruise", "tethered"])
def test_matches_sync_vector_env_bit_for_bit(mode: AutoresetMode, task: str) -> None:
    n, steps = 4, 40
    cfg = {"max_episode_steps": 13}
    native = AifmVectorEnv(task, num_envs=n, num_threads=2, autoreset_mode=mode, config=cfg)
    sync = SyncVectorEnv(
        [lambda: aifm.AifmEnv(task, config=cfg) for _ in range(n)], autoreset_mode=mode
    )
    o1, _ = native.reset(seed=21)
    o2, _ = sync.reset(seed=[21 + i for i in range(n)])
    assert o1.tobytes() == o2.tobytes()
    ends = 0
    for t in range(steps):
        a = actions(n, t)
        r1 = native.step(a)
        r2 = sync.step(a)
        for k in range(4):
            assert np.asarray(r1[k]).tobytes() == np.asarray(r2[k]).tobytes(), (t, k)
        i1, i2 = r1[4], r2[4]
        if mode == AutoresetMode.SAME_STEP and "final_obs" in i2:
            ends += int(i2["_final_obs"].sum())
            assert np.array_equal(i1["_final_obs"], i2["_final_obs"])
            for i in np.flatnonzero(i2["_final_obs"]):
                assert i1["final_obs"][i].tobytes() == i2["final_obs"][i].tobytes()
                assert i1["final_info"]["is_success"][i] == i2["final_info"]["is_success"][i]
        if mode == AutoresetMode.NEXT_STEP and "is_success" in i2:
            ends += int(i2["_is_success"].sum())
            assert np.array_equal(i1["_is_success"], i2["_is_success"])
            m = i2["_is_success"]
            assert np.array_equal(i1["is_success"][m], i2["is_success"][m])
    assert ends >= n


@pytest.mark.parametrize(("n", "threads"), [(1, 1), (7, 2), (64, 2)])
def test_env_i_equals_a_single_env_with_seed_s_plus_i(n: int, threads: int) -> None:
    venv = AifmVectorEnv("heading", num_envs=n, num_threads=threads)
    obs, _ = venv.reset(seed=5)
    k = n - 1
    single = aifm.AifmEnv("heading")
    so, _ = single.reset(seed=5 + k)
    assert obs[k].tobytes() == so.tobytes()
    for t in range(25):
        a = actions(n, t)
        obs, rew, *_ = venv.step(a)
        so, sr, *_ = single.step(a[k])
        assert obs[k].tobytes() == so.tobytes() and rew[k] == sr


def test_bad_input_raises_and_changes_nothing() -> None:
    venv = AifmVectorEnv("cruise", num_envs=3)
    venv.reset(seed=0)
    before = [venv.state(i) for i in range(3)]
    bad = np.zeros((3, 2), dtype=np.float32)
    bad[1, 0] = np.nan
    with pytest.raises(aifm.ActionError, match="env 1"):
        venv.step(bad)
    with pytest.raises(aifm.ActionError, match="shape"):
        venv.step(np.zeros((2, 2), dtype=np.float32))
    with pytest.raises(aifm.ActionError, match="dtype"):
        venv.step(np.full((3, 2), "x"))
    with pytest.raises(aifm.ConfigError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.array([1, 0, 1])})
    with pytest.raises(aifm.ConfigError, match="seed"):
        venv.reset(seed=[1, 2])
    with pytest.raises(aifm.ConfigError, match="seed"):
        venv.reset(seed=-1)
    assert [venv.state(i) for i in range(3)] == before
    # a masked reset restarts only the chosen env
    venv.step(np.zeros((3, 2), dtype=np.float32))
    venv.reset(seed=[None, 9, None], options={"reset_mask": np.array([False, True, False])})
    assert venv.state(1)["time_s"] == 0.0 and venv.state(0)["time_s"] > 0.0


def _assert_same_info(native: dict, sync: dict, where: str) -> None:
    assert set(native) == set(sync), (where, set(native) ^ set(sync))
    for k, v in sync.items():
        if isinstance(v, dict):
            _assert_same_info(native[k], v, f"{where}.{k}")
            continue
        a, b = np.asarray(native[k]), np.asarray(v)
        assert a.shape == b.shape and a.dtype == b.dtype, (where, k, a.dtype, b.dtype)
        if b.dtype == object:
            for x, y in zip(a, b, strict=True):
                assert (x is None and y is None) or np.asarray(x).tobytes() == y.tobytes()
        else:
            assert a.tobytes() == b.tobytes(), (where, k, a, b)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("task", ["heading", "tethered"])
def test_infos_match_sync_vector_env_at_reset_and_autoreset(mode: AutoresetMode, task: str) -> None:
    n, cfg = 3, {"max_episode_steps": 5}
    native = AifmVectorEnv(task, num_envs=n, autoreset_mode=mode, config=cfg)
    sync = SyncVectorEnv(
        [lambda: aifm.AifmEnv(task, config=cfg) for _ in range(n)], autoreset_mode=mode
    )
    _, i1 = native.reset(seed=8)
    _, i2 = sync.reset(seed=[8 + i for i in range(n)])
    assert any(k.startswith("target_") for k in i2)
    _assert_same_info(i1, i2, "reset")
    for t in range(12):
        a = actions(n, t)
        _assert_same_info(native.step(a)[4], sync.step(a)[4], f"step {t}")
    mask = np.array([True, False, True])
    _, i1 = native.reset(seed=[1, None, 2], options={"reset_mask": mask})
    _, i2 = sync.reset(seed=[1, None, 2], options={"reset_mask": mask})
    _assert_same_info(i1, i2, "masked reset")
