"""The old import paths keep working after the move into layers: the names users import, the
entry-point strings stored in registered specs, and pickles written by earlier releases."""

from __future__ import annotations

import importlib
import pickle

import aifm
import gymnasium as gym
import numpy as np
import pytest
from aifm.envs.env import AifmEnv
from aifm.envs.vector import AifmVectorEnv
from aifm.envs.wrappers import SyncTimeLimit

OLD_NAMES = [
    ("aifm.sb3", "AifmVecEnv", "aifm.sb3", "AifmVecEnv"),
    ("aifm.shm", "ShmVectorEnv", "aifm.shm.vector", "ShmVectorEnv"),
    ("aifm.shm", "ShmVecEnv", "aifm.shm.sb3", "ShmVecEnv"),
    ("aifm.vector", "AifmVectorEnv", "aifm.envs.vector", "AifmVectorEnv"),
    ("aifm.env", "AifmEnv", "aifm.envs.env", "AifmEnv"),
    ("aifm.wrappers", "SyncTimeLimit", "aifm.envs.wrappers", "SyncTimeLimit"),
    ("aifm", "Baseline", "aifm.envs.baseline", "Baseline"),
    ("aifm.evaluate", "evaluate", "aifm.evaluation.evaluate", "evaluate"),
    ("aifm.evaluate", "run_episodes", "aifm.evaluation.episodes", "run_episodes"),
    ("aifm.train", "train", "aifm.training.train", "train"),
    ("aifm.train", "core_sha256", "aifm._provenance", "core_sha256"),
    ("aifm.configs", "load_hyperparams", "aifm.training.hyperparams", "load_hyperparams"),
    ("aifm.render", "Renderer", "aifm.viz.renderer", "Renderer"),
]


@pytest.mark.parametrize(("old", "name", "new", "new_name"), OLD_NAMES)
def test_old_module_paths_give_the_same_objects(old: str, name: str, new: str, new_name: str):
    assert getattr(importlib.import_module(old), name) is getattr(
        importlib.import_module(new), new_name
    )


@pytest.mark.ray
def test_old_ray_paths_give_the_same_objects() -> None:
    pytest.importorskip("ray")
    import aifm.ray
    import aifm.ray.rllib
    from aifm.ray.sb3 import RayVecEnv
    from aifm.ray.vector import RayVectorEnv
    from aifm.training.rllib import build_config

    assert aifm.ray.RayVectorEnv is RayVectorEnv and aifm.ray.RayVecEnv is RayVecEnv
    assert aifm.ray.rllib.build_config is build_config


def test_registered_specs_point_at_the_new_modules() -> None:
    spec = gym.spec("AIFM/Heading-v0")
    assert spec.entry_point == "aifm.envs.env:AifmEnv"
    assert spec.vector_entry_point == "aifm.envs.vector:AifmVectorEnv"
    assert [w.entry_point for w in spec.additional_wrappers] == ["aifm.envs.wrappers:SyncTimeLimit"]


def test_specs_stored_with_the_old_entry_points_still_make_the_same_env() -> None:
    new = gym.spec("AIFM/Cruise-v0")
    # the registered tuple type (it lets make_vec use the native vector env), old strings
    wrappers = type(new.additional_wrappers)(
        gym.envs.registration.WrapperSpec(w.name, "aifm.wrappers:SyncTimeLimit", w.kwargs)
        for w in new.additional_wrappers
    )
    old = gym.envs.registration.EnvSpec(
        id="AIFM/OldPaths-v0",
        entry_point="aifm.env:AifmEnv",
        vector_entry_point="aifm.vector:AifmVectorEnv",
        kwargs=dict(new.kwargs),
        max_episode_steps=new.max_episode_steps,
        additional_wrappers=wrappers,
    )
    a, b = gym.make(old), gym.make(new)
    assert isinstance(a.unwrapped, AifmEnv)
    assert any(isinstance(w, SyncTimeLimit) for w in _wrappers(a))
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    for _ in range(5):
        act = np.array([0.3, -0.2], dtype=np.float32)
        oa = a.step(act)[0]
        ob = b.step(act)[0]
    assert oa.tobytes() == ob.tobytes()
    venv = gym.make_vec(old, num_envs=2, vectorization_mode="vector_entry_point")
    assert isinstance(venv, AifmVectorEnv)
    venv.close()


def _wrappers(env: gym.Env) -> list[gym.Env]:
    out = []
    while isinstance(env, gym.Wrapper):
        out.append(env)
        env = env.env
    return out


def test_a_pickle_naming_aifm_env_still_loads_and_continues_bit_for_bit() -> None:
    env = aifm.AifmEnv("heading", max_episode_steps=50)
    env.reset(seed=11)
    for _ in range(3):
        env.step(np.array([0.1, 0.4], dtype=np.float32))
    text = pickle.dumps(env, protocol=0)
    assert b"caifm.envs.env\nAifmEnv\n" in text
    old = text.replace(b"caifm.envs.env\nAifmEnv\n", b"caifm.env\nAifmEnv\n")  # as written before
    restored = pickle.loads(old)
    assert type(restored) is AifmEnv
    a = np.array([-0.5, 0.2], dtype=np.float32)
    assert restored.step(a)[0].tobytes() == env.step(a)[0].tobytes()
