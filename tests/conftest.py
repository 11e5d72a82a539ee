"""Shared fixtures (the three environment ids, a home for SB3's default log folder) and the
markers given by folder: tests/transports/shm are ``shm``, tests/transports/ray ``ray``,
tests/training and tests/evaluation ``slow`` (``pytest -m "not slow and not ray"``), and by
file: the env, vector and SB3 tests are ``gym_range`` (``make pytest`` runs them on the newest
Gymnasium of the supported range with everything else but the Ray tests, ``make pytest-ray``
on the lowest with the Ray tests); tiny trained runs of PPO, SAC and TD3 (the export tests)."""

from __future__ import annotations

import os
from pathlib import Path

import aifm
import pytest

HERE = Path(__file__).resolve().parent
MARKERS_BY_FOLDER = {
    "transports/shm": "shm",
    "transports/ray": "ray",
    "training": "slow",
    "evaluation": "slow",
}
GYM_RANGE_FILES = (
    "envs/test_env_checker.py",
    "envs/test_vector.py",
    "envs/test_gymnasium_api.py",
    "envs/test_vec_contract.py",
    "envs/test_sb3_vecenv.py",
    "training/test_sb3_smoke.py",
    "test_venvs.py",
)
"""The files whose tests run on both ends of the Gymnasium range (marker ``gym_range``)."""

ENV_IDS = list(aifm.ENV_IDS.values())


@pytest.fixture(params=ENV_IDS)
def env_id(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture(autouse=True, scope="session")
def _sb3_logdir(tmp_path_factory: pytest.TempPathFactory) -> None:
    """SB3's ``learn()`` without a logger makes a folder ``/tmp/SB3-<time>`` on every call:
    keep those inside pytest's own temporary tree."""
    os.environ["SB3_LOGDIR"] = str(tmp_path_factory.mktemp("sb3"))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        rel = Path(item.path).resolve().relative_to(HERE).as_posix()
        for folder, marker in MARKERS_BY_FOLDER.items():
            if rel.startswith(folder + "/"):
                item.add_marker(marker)
        if rel in GYM_RANGE_FILES:
            item.add_marker("gym_range")


# a few thousand steps: the weights and the VecNormalize statistics are no longer the initial
# ones (PPO updates; SAC/TD3 learn after 256 steps)
TINY_RUNS = {
    "ppo": ({"n_steps": 128, "batch_size": 128, "n_epochs": 2}, 2048, 4),
    "sac": ({"learning_starts": 256, "buffer_size": 4096, "batch_size": 64}, 1024, 2),
    "td3": ({"learning_starts": 256, "buffer_size": 4096, "batch_size": 64}, 1024, 2),
    # the shipped v1 entries' kind of policy: gSDE exploration, CAPS smoothness terms
    "ppo-gsde": (
        {
            "n_steps": 128,
            "batch_size": 128,
            "n_epochs": 2,
            "use_sde": True,
            "ent_coef": 1e-4,
            "smoothness": {"coef": 5.0, "temporal": 2.0},
        },
        2048,
        4,
    ),
}


@pytest.fixture(scope="session", params=list(TINY_RUNS))
def tiny_run(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run folder of ``aifm train`` on AIFM/Heading-v0 (PPO, SAC, TD3, PPO with gSDE and the
    smoothness terms), seed 5, no evaluations (its model is ``model.zip``)."""
    from aifm.train import train

    algo = request.param.split("-")[0]
    hp, steps, n_envs = TINY_RUNS[request.param]
    out = tmp_path_factory.mktemp(algo) / "run"
    train(
        algo,
        "AIFM/Heading-v0",
        n_envs=n_envs,
        timesteps=steps,
        seed=5,
        out=out,
        hyperparams=hp,
        eval_freq=0,
        checkpoint_freq=0,
        progress_bar=False,
        verbose=0,
    )
    return out
