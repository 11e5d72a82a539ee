"""Run every vendored upstream test once per aifm class it applies to, and skip, with the
reason, the tests that are about something aifm is not (the upstream suites' toy envs,
image or dict spaces, subprocess start methods).

Gymnasium's tests (``gymnasium/``) run over ``AifmVectorEnv``, ``ShmVectorEnv`` and
``RayVectorEnv``; stable-baselines3's (``sb3/``) over ``AifmVecEnv``, ``ShmVecEnv`` and
``RayVecEnv``. The Ray classes carry the marker ``ray``: ``make pytest-ray`` runs them (in the
Ray venv), ``make pytest`` does not. They share one local Ray instance for the session
(:func:`_ray_session`), and every env a test made is closed after it (the upstream tests do not
always close theirs, and a leaked actor would hold its CPU until the end of the session).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

import _aifm_factories as factories

#: test name (or name[param-id] prefix) -> why it does not apply to aifm
SKIP: dict[str, str] = {
    # stable-baselines3
    "test_vecenv_func_checker": "checks DummyVecEnv's own check of its env_fns list; an aifm "
    "batch takes no env_fns",
    "test_vecenv_custom_calls": "asserts CustomGymEnv's custom_method, current_step and "
    "current_options; the per-index set_attr, set_wrapper_attr and set_options contract it "
    "also checks is tested on aifm's envs in tests/test_vec_contract.py",
    "test_vecenv_terminal_obs": "asserts StepEnv's step counter observations",
    "test_vecenv_single_space": "about Discrete/MultiDiscrete/MultiBinary/Box toy spaces",
    "test_vecenv_dict_spaces": "dict observation spaces",
    "test_vecenv_tuple_spaces": "tuple observation spaces",
    "test_subproc_start_method": "subprocess start methods of SubprocVecEnv",
    "test_framestack_vecenv": "image observation spaces",
    "test_vec_env_is_wrapped": "Monitor-wrapped sub-envs and SubprocVecEnv: an aifm batch has "
    "no per-env Gymnasium wrappers (env_is_wrapped is False for all)",
    "test_vec_monitor_warn": "Monitor-wrapped sub-envs: an aifm batch has no per-env Gymnasium "
    "wrappers, so there is no double Monitor to warn about",
    "test_check_nan": "asserts NanAndInfEnv's NaN/inf observations for positive/negative "
    "actions (aifm refuses non-finite actions itself, tests/test_errors.py)",
    "test_vec_env[make_dict_env]": "dict observation spaces",
    "test_vec_env[make_image_env]": "image observation spaces",
    "test_get_original_dict": "dict observation spaces",
    "test_normalize_dict_selected_keys": "dict observation spaces",
    "test_her_normalization": "HER needs a goal-conditioned dict env",
    "test_sync_vec_normalize[make_dict_env]": "dict observation spaces",
    "test_discrete_obs": "discrete observation spaces",
    "test_non_dict_obs_keys": "about norm_obs_keys of non-dict envs (no env involved)",
    "test_offpolicy_normalization": "trains SAC/TD3 for 1000 steps on Pendulum to check "
    "VecNormalize's save/load; the aifm part (VecNormalize over the batch) is covered by "
    "test_vec_env and test_sync_vec_normalize",
    # Gymnasium
    "test_call_sync_vector_env": "asserts CartPole's gravity (9.8) and the rgb_array_list render "
    "mode, which aifm does not offer; call() is tested in tests/test_vec_contract.py",
    "test_sync_vector_env_seed": "about BipedalWalker's action-space seeding (box2d)",
    "test_check_spaces_sync_vector_env": "mixes envs of different spaces (CartPole and "
    "FrozenLake); an aifm batch has one task's spaces by construction",
    "test_vector_wrapper_equivalence[FilterObservation": "dict observation spaces",
    "test_vector_wrapper_equivalence[GrayscaleObservation": "image observations (CarRacing)",
    "test_vector_wrapper_equivalence[ResizeObservation": "image observations (CarRacing)",
    "test_vector_wrapper_equivalence[ReshapeObservation": "image observations (CarRacing)",
    "test_vector_wrapper_equivalence[DtypeObservation": "image observations (CarRacing)",
    "test_vector_wrapper_equivalence[ShmVectorEnv-FlattenObservation": "ShmVectorEnv returns "
    "read-only zero-copy views of the shared memory by default (a deliberate difference, "
    "README; copy=True gives writable copies) and Gymnasium's vectorised FlattenObservation "
    "writes into the observation array it gets",
    "test_vector_wrapper_equivalence[RescaleObservation": "its bounds are CartPole's four "
    "observation entries",
}


def _classes(path: Path) -> tuple[str, ...]:
    return factories.SB3_CLASSES if "sb3" in path.parts else factories.GYM_CLASSES


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "aifm_class" in metafunc.fixturenames:
        marks = {"Shm": pytest.mark.shm, "Ray": pytest.mark.ray}
        params = [
            pytest.param(c, marks=[m for k, m in marks.items() if c.startswith(k)])
            for c in _classes(Path(metafunc.definition.path))
        ]
        metafunc.parametrize("aifm_class", params, indirect=True)


@pytest.fixture(autouse=True)
def aifm_class(request: pytest.FixtureRequest) -> str:
    """The aifm class the upstream factories build for this test."""
    node = request.node
    callspec = getattr(node, "callspec", None)
    parts = callspec.id.split("-") if callspec is not None else []
    for key, why in SKIP.items():
        base, _, param = key.partition("[")
        wanted = param.rstrip("]").split("-") if param else []
        if node.originalname == base and all(w in parts for w in wanted):
            pytest.skip(f"not applicable to aifm: {why}")
    factories.CURRENT = request.param
    return request.param


@pytest.fixture(scope="session")
def _ray_session() -> object:
    """One local Ray instance for every Ray test of the session (4 logical CPUs: a test may
    hold two batches of one actor each, and nothing else runs in it), shut down at the end."""
    ray = pytest.importorskip("ray")
    if not ray.is_initialized():
        ray.init(num_cpus=4, include_dashboard=False, log_to_driver=False)
    yield None
    ray.shutdown()


@pytest.fixture(autouse=True, scope="session")
def _shm_domain() -> object:
    """A private iceoryx2 domain for the shm classes; removed at the end."""
    import secrets
    import shutil

    tag = secrets.token_hex(4)
    root = Path(f"/tmp/aifm-shm-upstream-{os.getpid()}-{tag}")
    prefix = f"aifmu{tag}_"
    old = {k: os.environ.get(k) for k in ("AIFM_SHM_ROOT", "AIFM_SHM_PREFIX")}
    os.environ["AIFM_SHM_ROOT"] = str(root)
    os.environ["AIFM_SHM_PREFIX"] = prefix
    try:
        yield None
    finally:
        if "aifm.shm" in sys.modules:
            from aifm import _core
            from aifm.shm import vector

            vector._stop_all()
            try:
                _core.shm_cleanup()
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


@pytest.fixture(autouse=True)
def _close_envs(request: pytest.FixtureRequest, aifm_class: str) -> object:
    """The upstream tests do not always close their envs: close every env the factories made
    for this test (the actors of a Ray env, the servers of a shm env)."""
    if aifm_class.startswith("Ray"):
        request.getfixturevalue("_ray_session")
    yield None
    while factories.MADE:
        factories.MADE.pop().close()
    if aifm_class.startswith("Shm"):
        from aifm.shm import vector

        vector._stop_all()
