"""Shared fixtures (the three environment ids, a home for SB3's default log folder) and the
markers given by folder: tests/transports/shm are ``shm``, tests/transports/ray ``ray``,
tests/training and tests/evaluation ``slow`` (``pytest -m "not slow and not ray"``)."""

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
