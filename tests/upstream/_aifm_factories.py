"""The env factories of the vendored upstream suites, made of aifm's vector classes.

The vendored files import these names in place of the upstream ones (``tests/upstream/vendor.py``
lists every edit): ``DummyVecEnv`` / ``SubprocVecEnv`` / ``make_vec_env`` (SB3) and
``AsyncVectorEnv`` / ``SyncVectorEnv`` (Gymnasium) build the aifm class under test,
:data:`CURRENT` (set per test by ``conftest.py``: every upstream test runs once per class).
They receive the upstream thunks (``lambda: gym.make(AIFM_ID)``, ``make_env(AIFM_ID, i)``),
call the first one to learn the env's task and configuration, and build one aifm batch of that
configuration with one env per thunk. A thunk that makes a non-aifm env (a toy env of the
upstream suite: FrozenLake, CustomGymEnv, GenericTestEnv...) skips the test, naming the env:
its assertions are about that env.

``AIFM_ID`` is the heading task with 40-step episodes (registered here as
``AIFM/HeadingShort-v0``), so that the suites' 100- to 1000-step loops cross many autoresets.
"""

from __future__ import annotations

from typing import Any

import aifm  # noqa: F401  (registers the envs)
import gymnasium as gym
import numpy as np
import pytest
from aifm.envs.env import AifmEnv

#: The env the upstream tests are pointed at.
AIFM_ID = "AIFM/HeadingShort-v0"
SHORT = 40

_base = gym.spec("AIFM/Heading-v0")
if AIFM_ID not in gym.registry:
    gym.register(
        id=AIFM_ID,
        entry_point=_base.entry_point,
        vector_entry_point=_base.vector_entry_point,
        max_episode_steps=SHORT,
        kwargs=dict(_base.kwargs),
        additional_wrappers=_base.additional_wrappers,
    )

#: The aifm class the factories build now ("AifmVectorEnv", "ShmVecEnv", ...).
CURRENT: str = "AifmVectorEnv"

GYM_CLASSES = ("AifmVectorEnv", "ShmVectorEnv", "RayVectorEnv")
SB3_CLASSES = ("AifmVecEnv", "ShmVecEnv", "RayVecEnv")

#: The envs the factories made for the current test (``conftest.py`` closes them after it).
MADE: list[Any] = []


def _config_of(thunk: Any) -> tuple[str, dict[str, Any], int | None]:
    """The task, configuration and seed of the env a thunk makes (skips for a non-aifm env)."""
    seed = getattr(thunk, "aifm_seed", None)
    env = thunk()
    try:
        base = env.unwrapped
        if not isinstance(base, AifmEnv):
            pytest.skip(f"the test's env is {type(base).__name__}, not an aifm env: "
                        "its assertions are about that env")  # fmt: skip
        kw = {k: v for k, v in base._init_kwargs.items() if v is not None and k != "task"}
        return base.task, kw, seed
    finally:
        env.close()


def _vector(task: str, n: int, mode: Any, kw: dict[str, Any]) -> Any:
    if CURRENT == "AifmVectorEnv":
        from aifm.envs.vector import AifmVectorEnv

        return AifmVectorEnv(task, num_envs=n, autoreset_mode=mode, **kw)
    if CURRENT == "ShmVectorEnv":
        from aifm.shm import ShmVectorEnv

        return ShmVectorEnv(task, num_envs=n, autoreset_mode=mode, **kw)
    if CURRENT == "RayVectorEnv":
        from aifm.ray import RayVectorEnv

        return RayVectorEnv(task, num_envs=n, num_actors=1, autoreset_mode=mode, **kw)
    raise AssertionError(f"{CURRENT} is not a Gymnasium vector class")


def AsyncVectorEnv(
    env_fns: list[Any],
    shared_memory: bool = True,
    autoreset_mode: Any = gym.vector.AutoresetMode.NEXT_STEP,
    **_: Any,
) -> Any:
    """Gymnasium's vectoriser signature; builds :data:`CURRENT` (shared memory is the shm
    class's business, the flag is ignored)."""
    task, kw, seed = _config_of(env_fns[0])
    venv = _vector(task, len(env_fns), autoreset_mode, kw)
    MADE.append(venv)
    if seed is not None:  # make_env seeds each env and its action space: do the same
        seeds = [getattr(f, "aifm_seed", None) for f in env_fns]
        venv.reset(seed=seeds)
        venv.action_space.seed(seed)
    return venv


SyncVectorEnv = AsyncVectorEnv


def aifm_make_vec(id: str, num_envs: int = 1, **kwargs: Any) -> Any:
    """``gym.make_vec(id, num_envs)`` with :data:`CURRENT` as the vectoriser."""
    return AsyncVectorEnv([lambda: gym.make(id, **kwargs)] * num_envs)


def make_env(env_name: str, seed: int, **kwargs: Any) -> Any:
    """Gymnasium's ``tests.vector.testing_utils.make_env``, unchanged but for the seed it
    carries (so that the aifm factories can seed their envs the same way)."""

    def _make() -> Any:
        env = gym.make(env_name, disable_env_checker=True, **kwargs)
        env.action_space.seed(seed)
        env.reset(seed=seed)
        return env

    _make.aifm_seed = seed  # type: ignore[attr-defined]
    return _make


def assert_rng_equal(rng_1: np.random.Generator, rng_2: np.random.Generator) -> None:
    """Gymnasium's ``tests.vector.testing_utils.assert_rng_equal``."""
    assert rng_1.bit_generator.state == rng_2.bit_generator.state


#: ``tests.envs.utils.all_testing_env_specs`` for aifm: the aifm specs.
all_testing_env_specs = [gym.spec(AIFM_ID)]


class _NotAifm:
    """Stands for an upstream toy env or space: using it skips the test."""

    def __init__(self, what: str) -> None:
        self.what = what

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        pytest.skip(f"the test is about Gymnasium's {self.what}, not an aifm env")


GenericTestEnv = _NotAifm("GenericTestEnv (a toy env with custom reset/step functions)")
CustomSpace = _NotAifm("CustomSpace")
make_custom_space_env = _NotAifm("CustomSpaceEnv (custom spaces)")
#: Gymnasium's toy spaces: one case, whose GenericTestEnv skips the test with the reason.
TESTING_SPACES: list[Any] = [None]
TESTING_SPACES_IDS: list[str] = ["gymnasium-toy-spaces"]


# ----------------------------------------------------------------------------- SB3
def _vec(task: str, n: int, kw: dict[str, Any]) -> Any:
    render_mode = kw.pop("render_mode", None)
    if CURRENT == "AifmVecEnv":
        from aifm.sb3 import AifmVecEnv

        return AifmVecEnv(task, n_envs=n, env_kwargs=kw, render_mode=render_mode)
    if CURRENT == "ShmVecEnv":
        from aifm.shm import ShmVecEnv

        return ShmVecEnv(task, n_envs=n, env_kwargs=kw, render_mode=render_mode)
    if CURRENT == "RayVecEnv":
        from aifm.ray import RayVecEnv

        return RayVecEnv(task, n_envs=n, num_actors=1, env_kwargs=kw, render_mode=render_mode)
    raise AssertionError(f"{CURRENT} is not an SB3 VecEnv class")


def DummyVecEnv(env_fns: list[Any], **_: Any) -> Any:
    """SB3's ``DummyVecEnv(env_fns)`` signature; builds :data:`CURRENT`."""
    task, kw, _seed = _config_of(env_fns[0])
    venv = _vec(task, len(env_fns), kw)
    MADE.append(venv)
    return venv


SubprocVecEnv = DummyVecEnv


def make_vec_env(env_id: str, n_envs: int = 1, seed: int | None = None, **kwargs: Any) -> Any:
    """SB3's ``make_vec_env`` with :data:`CURRENT` as ``vec_env_cls``: the env kwargs of the
    call configure the batch; ``seed`` seeds it as SB3's does (``seed + i``)."""
    env_kwargs = dict(kwargs.get("env_kwargs") or {})
    venv = DummyVecEnv([lambda: gym.make(env_id, **env_kwargs)] * n_envs)
    if seed is not None:
        venv.seed(seed)
        venv.action_space.seed(seed)
    return venv
