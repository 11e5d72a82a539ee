"""Provenance: the build hash matches the checkout, a stale build is detected (and warned about
at import), and run folders and reports record which core ran."""

from __future__ import annotations

import os
from pathlib import Path

import aifm
import pytest
from aifm import _core, _provenance


def _repo() -> Path:
    return Path(aifm.__file__).resolve().parents[2]


def test_build_hash_matches_the_checkout() -> None:
    root = _repo()
    if not (root / "env-core").is_dir():
        pytest.skip("not a source checkout")
    built = os.stat(_core.__file__).st_mtime
    if _provenance.stale_build(root, _core.built_source_hash(), built) or any(
        p.stat().st_mtime > built for _, p in _provenance._source_files(root)
    ):
        pytest.skip("Rust sources changed after the build: run `make develop`")
    assert _core.built_source_hash() == _provenance.checkout_source_hash(root)


def test_stale_build_detection(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    src = tmp_path / "env-core" / "src"
    src.mkdir(parents=True)
    (src / "lib.rs").write_text("fn main() {}\n")
    (tmp_path / "bindings" / "python" / "src").mkdir(parents=True)
    (tmp_path / "bindings" / "python" / "src" / "lib.rs").write_text("// x\n")
    h = _provenance.checkout_source_hash(tmp_path)
    later = max(p.stat().st_mtime for _, p in _provenance._source_files(tmp_path)) + 10
    assert not _provenance.stale_build(tmp_path, h, later)
    assert _provenance.stale_build(tmp_path, None, later)  # a build from before the hash existed
    os.utime(src / "lib.rs", (later + 5, later + 5))  # touched, same contents: current
    assert not _provenance.stale_build(tmp_path, h, later)
    (src / "lib.rs").write_text("fn main() { 1; }\n")
    os.utime(src / "lib.rs", (later + 5, later + 5))
    assert _provenance.stale_build(tmp_path, h, later)
    monkeypatch.setattr(_provenance, "stale_build", lambda *a: True)
    with pytest.warns(RuntimeWarning, match="older than the Rust sources.*make develop"):
        _provenance.warn_if_stale()


def test_provenance_records_the_source_hash() -> None:
    assert _provenance.versions()["core_source_sha256"] == _core.built_source_hash()
