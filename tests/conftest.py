"""Shared fixtures: the three environment ids."""

from __future__ import annotations

import aifm
import pytest

ENV_IDS = list(aifm.ENV_IDS.values())


@pytest.fixture(params=ENV_IDS)
def env_id(request: pytest.FixtureRequest) -> str:
    return request.param
