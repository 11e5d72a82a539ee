"""The vector-env contract of Gymnasium's ``SyncVectorEnv`` and SB3's ``DummyVecEnv``, on every
aifm path (issue 14): unseeded envs seeded from OS entropy with the seed recorded, infos masked
as ``SyncVectorEnv``'s, per-env ``set_attr``, SB3 ``set_options``, ``reset_mask`` and ``step``
argument errors, ``call``/``get_attr``/``set_attr`` on the Gymnasium classes. The upstream
suites themselves run in ``tests/upstream/``."""

from __future__ import annotations

import os
import secrets
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import aifm
import gymnasium as gym
import numpy as np
import pytest
from aifm import shm
from aifm.envs.vector import AifmVectorEnv
from aifm.sb3 import AifmVecEnv
from aifm.shm import vector as shm_vector
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode, SyncVectorEnv

ID = "AIFM/Heading-v0"
SHORT = {"max_episode_steps": 7}  # episodes end within the tests' loops


@pytest.fixture(scope="module", autouse=True)
def domain() -> Iterator[None]:
    """A private iceoryx2 domain for the shm envs of this module."""
    tag = secrets.token_hex(4)
    root = Path(f"/tmp/aifm-shm-contract-{os.getpid()}-{tag}")
    prefix = f"aifmc{tag}_"
    old = {k: os.environ.get(k) for k in ("AIFM_SHM_ROOT", "AIFM_SHM_PREFIX")}
    os.environ["AIFM_SHM_ROOT"], os.environ["AIFM_SHM_PREFIX"] = str(root), prefix
    try:
        yield
    finally:
        shm_vector._stop_all()
        try:
            aifm._core.shm_cleanup()
        except Exception:
            pass
        shutil.rmtree(root, ignore_errors=True)
        for f in Path("/dev/shm").glob(prefix + "*"):
            f.unlink(missing_ok=True)
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@pytest.fixture
def closing() -> Iterator[Callable[[Any], Any]]:
    objs: list[Any] = []
    yield lambda x: objs.append(x) or x
    for x in reversed(objs):
        x.close()


def gym_vector(kind: str, n: int, mode: Any = AutoresetMode.NEXT_STEP, **kw: Any) -> Any:
    if kind == "native":
        return AifmVectorEnv("heading", num_envs=n, autoreset_mode=mode, **kw)
    return shm.ShmVectorEnv("heading", num_envs=n, autoreset_mode=mode, **kw)


def sb3_vec(kind: str, n: int, **kw: Any) -> Any:
    if kind == "native":
        return AifmVecEnv(ID, n_envs=n, **kw)
    return shm.ShmVecEnv(ID, n_envs=n, **kw)


KINDS = ["native", pytest.param("shm", marks=pytest.mark.shm)]


# ------------------------------------------------------------------ 1. unseeded envs
@pytest.mark.parametrize("kind", KINDS)
def test_unseeded_vector_envs_differ_and_record_replayable_seeds(kind: str, closing: Any) -> None:
    venv = closing(gym_vector(kind, 8))
    obs, info = venv.reset()
    assert len({row.tobytes() for row in obs}) == 8
    assert len(set(info["target_heading_rad"].tolist())) == 8
    seeds = venv.np_random_seed
    assert len(set(seeds)) == 8 and all(0 <= s < 2**63 for s in seeds)
    assert venv.get_attr("np_random_seed") == seeds
    # a later unseeded reset continues the streams (new episodes, same recorded seeds)
    obs2, _ = venv.reset()
    assert venv.np_random_seed == seeds and obs2.tobytes() != obs.tobytes()
    # the recorded seeds replay the first episode bit for bit
    again, info_again = venv.reset(seed=list(seeds))
    assert again.tobytes() == obs.tobytes()
    assert data_equivalence(info_again, info, exact=True)


@pytest.mark.parametrize("kind", KINDS)
def test_unseeded_sb3_vec_envs_differ_and_replay(kind: str, closing: Any) -> None:
    venv = closing(sb3_vec(kind, 8))
    obs = venv.reset()
    assert len({row.tobytes() for row in obs}) == 8
    seeds = venv.np_random_seed
    assert len(set(seeds)) == 8 and venv.get_attr("np_random_seed") == list(seeds)
    ref = closing(sb3_vec(kind, 8))
    ref.seed(seeds[0])  # drawn as one base s, env i getting s + i: seed(s) replays
    assert ref.reset().tobytes() == obs.tobytes()


def test_unseeded_single_envs_and_make_vec_differ() -> None:
    a, b = gym.make(ID), gym.make(ID)
    oa, ia = a.reset()
    ob, ib = b.reset()
    assert oa.tobytes() != ob.tobytes() and ia["target_heading_rad"] != ib["target_heading_rad"]
    seed = a.unwrapped.np_random_seed
    assert 0 <= seed < 2**63
    assert a.reset(seed=seed)[0].tobytes() == oa.tobytes()
    obs, _ = gym.make_vec(ID, num_envs=8).reset()
    assert len({row.tobytes() for row in obs}) == 8


def test_np_random_seed_read_before_the_first_reset_is_the_seed_it_uses() -> None:
    env = aifm.AifmEnv("heading")
    seed = env.np_random_seed
    obs, _ = env.reset()
    assert env.np_random_seed == seed
    assert aifm.AifmEnv("heading").reset(seed=seed)[0].tobytes() == obs.tobytes()
    venv = AifmVectorEnv("heading", num_envs=3)
    seeds = venv.np_random_seed
    obs, _ = venv.reset()
    assert venv.np_random_seed == seeds
    assert (
        AifmVectorEnv("heading", num_envs=3).reset(seed=list(seeds))[0].tobytes() == obs.tobytes()
    )


def test_two_processes_without_a_seed_differ() -> None:
    code = (
        "import aifm, gymnasium as gym; e = gym.make('AIFM/Heading-v0'); o, _ = e.reset(); "
        "print(o.tobytes().hex(), e.unwrapped.np_random_seed)"
    )
    runs = [
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        for _ in range(2)
    ]
    (o1, s1), (o2, s2) = (r.stdout.split() for r in runs)
    assert o1 != o2 and s1 != s2
    env = gym.make(ID)
    assert env.reset(seed=int(s1))[0].tobytes().hex() == o1  # replayable from the record


def test_seeded_resets_are_unchanged_by_the_entropy_default() -> None:
    """With a seed nothing draws from entropy: two envs seeded alike agree bit for bit, and
    the vector env equals the single env seeded s + i."""
    venv = AifmVectorEnv("heading", num_envs=3)
    obs, _ = venv.reset(seed=5)
    assert venv.np_random_seed == (5, 6, 7)
    for i in range(3):
        assert aifm.AifmEnv("heading").reset(seed=5 + i)[0].tobytes() == obs[i].tobytes()


# ---------------------------------------------- 2. infos equal SyncVectorEnv's, every mode
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_infos_equal_sync_vector_env_bit_for_bit(
    kind: str, mode: AutoresetMode, closing: Any
) -> None:
    """Episodes of 4, 6 and 9 steps end at different steps, so infos mix envs that stepped,
    finished and were reset: values must be zero where the mask is False."""
    lengths = (4, 6, 9)
    ref = SyncVectorEnv(
        [lambda k=k: gym.make(ID, max_episode_steps=k) for k in lengths], autoreset_mode=mode
    )
    configs = [{"max_episode_steps": k} for k in lengths]
    venv = closing(gym_vector(kind, 3, mode, configs=configs))
    r_obs, r_info = ref.reset(seed=11)
    v_obs, v_info = venv.reset(seed=11)
    assert data_equivalence(v_obs, r_obs, exact=True)
    assert data_equivalence(v_info, r_info, exact=True)
    rng = np.random.default_rng(0)
    for t in range(25):
        a = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        got, want = venv.step(a), ref.step(a)
        for g, w in zip(got, want, strict=True):
            assert data_equivalence(g, w, exact=True), (t, g, w)
        done = want[2] | want[3]
        if mode == AutoresetMode.DISABLED and done.any():
            r_ret = ref.reset(options={"reset_mask": done.copy()})
            v_ret = venv.reset(options={"reset_mask": done.copy()})
            assert data_equivalence(v_ret, r_ret, exact=True)


# ----------------------------------------------------------- 3. per-index set_attr (SB3)
@pytest.mark.parametrize("kind", KINDS)
def test_sb3_set_attr_is_per_index(kind: str, closing: Any) -> None:
    venv = closing(sb3_vec(kind, 3))
    assert not venv.has_attr("dummy1")
    for i in range(3):
        assert venv.set_attr("dummy1", i, indices=i) is None
    assert venv.get_attr("dummy1") == [0, 1, 2]
    assert venv.get_attr("dummy1", indices=[0, 2]) == [0, 2]
    assert venv.env_method("set_wrapper_attr", "dummy1", 12, indices=[0, -1]) == [True, True]
    assert venv.get_attr("dummy1") == [12, 1, 12]
    venv.set_attr("dummy1", 42)
    assert venv.get_attr("dummy1") == [42, 42, 42]
    with pytest.raises(aifm.ConfigError, match="'config' is shared by every env"):
        venv.set_attr("config", {}, indices=1)
    with pytest.raises(AttributeError):
        venv.get_attr("no_such_attribute")


# ------------------------------------------------------------------- 4. SB3 set_options
@pytest.mark.parametrize("kind", KINDS)
def test_sb3_set_options_reach_the_next_reset_only(kind: str, closing: Any) -> None:
    venv = closing(sb3_vec(kind, 2, seed=3))
    venv.set_options([{"target_heading": 0.5, "initial_heading": 0.25}, {}])
    obs = venv.reset()
    ref0 = aifm.AifmEnv("heading")
    o0, i0 = ref0.reset(seed=3, options={"target_heading": 0.5, "initial_heading": 0.25})
    o1, i1 = aifm.AifmEnv("heading").reset(seed=4)
    assert obs[0].tobytes() == o0.tobytes() and obs[1].tobytes() == o1.tobytes()
    assert venv.reset_infos[0]["target_heading_rad"] == i0["target_heading_rad"]
    assert venv.reset_infos[1]["target_heading_rad"] == i1["target_heading_rad"]
    # the options were for that reset only: the next one continues env 0 with the defaults
    venv.reset()
    ref0.reset()
    assert venv.env_method("state", indices=0)[0] == ref0.state()
    with pytest.raises(aifm.ConfigError, match="unknown reset option"):
        venv.set_options({"hello": 1})


def test_gymnasium_reset_options_apply_to_every_env_reset() -> None:
    venv = AifmVectorEnv("heading", num_envs=2)
    obs, info = venv.reset(seed=1, options={"initial_heading": 0.5})
    for i in range(2):
        o, inf = aifm.AifmEnv("heading").reset(seed=1 + i, options={"initial_heading": 0.5})
        assert obs[i].tobytes() == o.tobytes()
        assert info["target_heading_rad"][i] == inf["target_heading_rad"]


# ------------------------------------------------------- 5. reset_mask as Gymnasium's
@pytest.mark.parametrize("kind", KINDS)
def test_reset_mask_semantics_and_errors(kind: str, closing: Any) -> None:
    venv = closing(gym_vector(kind, 3, AutoresetMode.DISABLED))
    obs, _ = venv.reset(seed=[0, 1, 2], options={"reset_mask": np.ones(3, dtype=bool)})
    ref = AifmVectorEnv("heading", num_envs=3).reset(seed=[0, 1, 2])[0]
    assert obs.tobytes() == ref.tobytes()  # an all-True first mask is a full reset
    state = venv.call("state")
    bad = [
        (np.zeros(3, dtype=bool), aifm.ResetMaskError, ValueError, "must contain a boolean"),
        (np.array([1, 1, 0]), aifm.ResetMaskTypeError, TypeError, "dtype=np.bool_`, got int64"),
        ([True, True, True], aifm.ResetMaskTypeError, TypeError, "must be a numpy array"),
        (np.ones(4, dtype=bool), aifm.ResetMaskError, ValueError, r"shape `\(3,\)`, got \(4,\)"),
    ]
    for mask, cls, builtin, match in bad:
        with pytest.raises(cls, match=match) as e:
            venv.reset(options={"reset_mask": mask})
        assert isinstance(e.value, builtin) and isinstance(e.value, AssertionError)
    assert venv.call("state") == state  # nothing changed


# --------------------------------------------------- 6. step(0) and np_random_seed
@pytest.mark.parametrize("kind", KINDS)
def test_step_with_a_scalar_is_a_type_error_and_seeds_are_per_env(kind: str, closing: Any) -> None:
    venv = closing(gym_vector(kind, 4))
    venv.reset(seed=42)
    assert venv.np_random_seed == (42, 43, 44, 45)
    venv.reset()
    assert venv.np_random_seed == (42, 43, 44, 45)
    state = venv.call("state")
    with pytest.raises(TypeError) as e:
        venv.step(0)
    assert isinstance(e.value, aifm.ActionTypeError) and isinstance(e.value, aifm.ActionError)
    with pytest.raises(ValueError):
        venv.step(np.zeros((3, 2), dtype=np.float32))
    assert venv.call("state") == state


# ----------------------------------------------- 7. call / get_attr / set_attr (Gymnasium)
@pytest.mark.parametrize("kind", KINDS)
def test_gymnasium_call_get_attr_set_attr(kind: str, closing: Any) -> None:
    venv = closing(gym_vector(kind, 3, render_mode="rgb_array"))
    venv.reset(seed=0)
    assert venv.get_attr("observation_space") == (venv.single_observation_space,) * 3
    assert venv.get_attr("task") == ("heading",) * 3
    states = venv.call("state")
    assert len(states) == 3 and states[1] == venv.state(1)
    frames = venv.call("render")
    assert len(frames) == 3 and all(f.shape == (360, 480, 3) for f in frames)
    venv.set_attr("gravity", [9.81, 3.72, 8.87])
    assert venv.get_attr("gravity") == (9.81, 3.72, 8.87)
    assert venv.call("gravity") == (9.81, 3.72, 8.87)
    venv.set_attr("gravity", 1.0)
    assert venv.get_attr("gravity") == (1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="length equal to the number of environments"):
        venv.set_attr("gravity", [1.0])
    with pytest.raises(aifm.ConfigError, match="'task' is shared"):
        venv.set_attr("task", ["cruise"] * 3)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        venv.get_attr("nope")


# ------------------------------------------- 8. shm final_obs and metrics in every mode
@pytest.mark.shm
@pytest.mark.parametrize("mode", ["next_step", "same_step", "disabled"])
def test_shm_final_obs_and_metrics_rows_are_set_where_done_in_every_mode(
    mode: str, closing: Any
) -> None:
    """docs/shm_protocol.md §6: with ANY_DONE, `final_obs` and `metrics` hold the finished
    episodes' rows, whatever the autoreset mode (they were 0 in next_step mode)."""
    venv = closing(shm.ShmVectorEnv("heading", num_envs=2, autoreset_mode=mode, **SHORT))
    venv.reset(seed=0)
    single = [aifm.AifmEnv("heading", **SHORT) for _ in range(2)]
    for i, e in enumerate(single):
        e.reset(seed=i)
    a = np.full((2, 2), 0.2, dtype=np.float32)
    for _ in range(SHORT["max_episode_steps"]):
        out = venv.client.step(a)
        last = [e.step(a[i]) for i, e in enumerate(single)]
    assert out["done"].all()
    for i, (obs, *_rest, info) in enumerate(last):
        assert out["final_obs"][i].tobytes() == obs.tobytes()
        names = venv.metric_names
        assert out["metrics"][i].tolist() == [info[k] for k in names]


@pytest.mark.parametrize("mode", ["next_step", "same_step", "disabled"])
def test_batch_final_obs_rows_are_set_where_done_in_every_mode(mode: str) -> None:
    """The core batch writes the finished episodes' last observations in every mode (the shm
    server sends its buffers as they are)."""
    from aifm.config import to_json

    batch = aifm._core.BatchEnv("heading", 2, to_json(SHORT), None, 1, mode)
    batch.reset([0, 1])
    single = [aifm.AifmEnv("heading", **SHORT) for _ in range(2)]
    for i, e in enumerate(single):
        e.reset(seed=i)
    a = np.full((2, 2), 0.2, dtype=np.float32)
    for _ in range(SHORT["max_episode_steps"]):
        out = batch.step(a)
        last = [e.step(a[i])[0] for i, e in enumerate(single)]
    assert out["done"].all()
    for i in range(2):
        assert out["final_obs"][i].tobytes() == last[i].tobytes()
