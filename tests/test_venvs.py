"""The venvs ``make`` builds are what ``pyproject.toml`` declares: Gymnasium at the newest
(``.venv``) and the lowest (``.venv-ray``) end of the supported range, and no Ray in the venv
``make train`` uses. ``AIFM_VENV_ROLE`` (set by ``make pytest`` / ``make pytest-ray``) says
which venv this is; without it only the range is checked."""

from __future__ import annotations

import importlib.util
import os
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.version import Version

ROLE = os.environ.get("AIFM_VENV_ROLE")
PYPROJECT = tomllib.loads((Path(__file__).resolve().parent.parent / "pyproject.toml").read_text())


def declared(name: str) -> Requirement:
    for r in PYPROJECT["project"]["dependencies"]:
        req = Requirement(r)
        if req.name == name:
            return req
    raise AssertionError(f"{name} is not a dependency in pyproject.toml")


def bounds(req: Requirement) -> tuple[Version, Version]:
    low = [Version(s.version) for s in req.specifier if s.operator == ">="]
    high = [Version(s.version) for s in req.specifier if s.operator == "<"]
    assert len(low) == 1 and len(high) == 1, f"{req}: want one >= and one < bound"
    return low[0], high[0]


def test_gymnasium_is_inside_the_declared_range() -> None:
    req = declared("gymnasium")
    assert req.specifier.contains(metadata.version("gymnasium")), (
        f"gymnasium {metadata.version('gymnasium')} is outside pyproject's {req}"
    )
    low, high = bounds(req)
    assert low < high


@pytest.mark.skipif(ROLE is None, reason="not run by make (AIFM_VENV_ROLE unset)")
def test_gymnasium_is_at_the_end_this_venv_tests() -> None:
    """.venv runs the newest minor release below the upper bound, .venv-ray the lower bound
    itself: together the env, vector and SB3 tests cover both ends of the declared range."""
    low, high = bounds(declared("gymnasium"))
    have = Version(metadata.version("gymnasium"))
    if ROLE == "ray":
        assert have == low, f"the Ray venv should test gymnasium {low}, it has {have}"
    else:
        assert (have.major, have.minor) == (high.major, high.minor - 1), (
            f"the main venv should test the newest gymnasium below {high}, it has {have}"
        )


@pytest.mark.skipif(ROLE is None, reason="not run by make (AIFM_VENV_ROLE unset)")
def test_ray_only_in_the_ray_venv() -> None:
    """The venv of make train (.venv) holds aifm[train] and no Ray; the Ray tests' venv has it."""
    has_ray = importlib.util.find_spec("ray") is not None
    assert has_ray == (ROLE == "ray"), f"AIFM_VENV_ROLE={ROLE} but ray installed: {has_ray}"


def test_stable_baselines3_is_the_declared_one() -> None:
    req = [Requirement(r) for r in PYPROJECT["project"]["optional-dependencies"]["sb3"]]
    assert [r.name for r in req] == ["stable-baselines3"]
    assert req[0].specifier.contains(metadata.version("stable-baselines3"))
