"""Shared fixtures: the three environment ids, and a home for SB3's default log folder."""

from __future__ import annotations

import os

import aifm
import pytest

ENV_IDS = list(aifm.ENV_IDS.values())


@pytest.fixture(params=ENV_IDS)
def env_id(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture(autouse=True, scope="session")
def _sb3_logdir(tmp_path_factory: pytest.TempPathFactory) -> None:
    """SB3's ``learn()`` without a logger makes a folder ``/tmp/SB3-<time>`` on every call:
    keep those inside pytest's own temporary tree."""
    os.environ["SB3_LOGDIR"] = str(tmp_path_factory.mktemp("sb3"))
