"""Optional extras stay optional: the core package never imports Ray or RLlib, and a missing
optional package is reported as the aifm extra that installs it."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import aifm
import pytest
from aifm import cli
from aifm._extras import extra_requirements, require_extra

PYPROJECT = Path(__file__).resolve().parents[2] / "pyproject.toml"


def test_aifm_does_not_import_ray() -> None:
    code = (
        "import sys, aifm, aifm.vector, aifm.sb3, aifm.evaluate, aifm.train, aifm.shm, aifm.cli\n"
        "aifm.cli.build_parser()\n"
        "bad = sorted(m for m in sys.modules if m == 'ray' or m.startswith('ray.'))\n"
        "assert not bad, bad\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr


def test_aifm_and_its_command_line_need_only_numpy_and_gymnasium() -> None:
    # the training back end imports SB3 and torch at its top: the CLI reaches it per command
    code = (
        "import sys, aifm, aifm.cli, aifm.evaluation\n"
        "aifm.cli.build_parser()\n"
        "heavy = ('ray', 'stable_baselines3', 'torch', 'matplotlib')\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in heavy)\n"
        "assert not bad, bad\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr


def _names(reqs: list[str]) -> list[str]:
    """The distribution names of requirements, normalised (PEP 503: metadata may lower-case)."""
    names = [re.match(r"[A-Za-z0-9._-]+", r).group(0) for r in reqs]  # type: ignore[union-attr]
    return [re.sub(r"[-_.]+", "-", n).lower() for n in names]


def test_extras_read_back_from_the_metadata_are_pyprojects() -> None:
    """require_extra knows an extra's packages from aifm's installed metadata: the lists of
    pyproject.toml, not a second table."""
    extras = tomllib.loads(PYPROJECT.read_text())["project"]["optional-dependencies"]
    for extra, reqs in extras.items():
        assert _names(extra_requirements(extra)) == list(dict.fromkeys(_names(reqs))), extra


def test_a_missing_package_names_its_extra(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Without tqdm, `aifm train` said stable-baselines3's "You must install tqdm and rich in
    order to use the progress bar callback" once training started; now it refuses up front,
    naming the extra, and writes no run folder."""
    real = metadata.distribution

    def without_tqdm(name: str) -> metadata.Distribution:
        if name == "tqdm":
            raise metadata.PackageNotFoundError(name)
        return real(name)

    monkeypatch.setattr(metadata, "distribution", without_tqdm)
    out = tmp_path / "run"
    assert cli.main(["train", "--timesteps", "64", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "aifm: error: aifm train needs the 'train' extra: pip install 'aifm[train]' (missing: tqdm)"
    )
    assert not out.exists()
    with pytest.raises(aifm.MissingDependency, match=r"aifm\[train\]") as e:
        require_extra("train", "aifm train")
    assert isinstance(e.value, ImportError) and isinstance(e.value, aifm.AifmError)


def test_a_module_that_does_not_import_names_its_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    """Installed by its metadata but not importable (a broken or shadowed install): the check
    imports the named modules too, and says which one failed."""
    monkeypatch.setitem(sys.modules, "tqdm", None)  # import raises ImportError
    with pytest.raises(aifm.MissingDependency) as e:
        require_extra("train", "aifm train", "yaml", "tqdm")
    assert str(e.value) == (
        "aifm train needs the 'train' extra: pip install 'aifm[train]' (missing: tqdm)"
    )
    assert isinstance(e.value.__cause__, ImportError)
