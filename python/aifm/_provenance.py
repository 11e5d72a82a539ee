"""Provenance: which aifm, which compiled core and which libraries produced a result.

* :func:`core_sha256` hashes the compiled core actually loaded (a git commit does not say
  which build of a dirty tree ran);
* :func:`versions` is the block stored in run folders (``versions.yml``) and evaluation
  reports (``evaluation.json``);
* :func:`checkout_source_hash` hashes the Rust sources of a checkout as
  ``bindings/python/build.rs`` does at build time, and :func:`warn_if_stale` warns at import
  when the loaded core was built from other sources (edited without ``make develop``).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
import warnings
from pathlib import Path
from typing import Any

from . import _core

__all__ = ["__version__", "checkout_source_hash", "core_sha256", "versions", "warn_if_stale"]

__version__ = "0.1.0"


def core_sha256() -> str | None:
    """SHA-256 of the compiled core (``aifm/_core*.so``) actually loaded: the git commit does
    not say which build of a dirty tree ran, this does."""
    path = getattr(_core, "__file__", None)
    if not path:
        return None
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        r = subprocess.run(
            ["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def versions(env_config: dict[str, Any] | None = None) -> dict[str, Any]:
    """Versions of aifm, its core and the libraries, the git commit of the source tree (and
    whether it had local changes), and with ``env_config`` the SHA-256 of that resolved env
    configuration."""
    out: dict[str, Any] = {
        "aifm": __version__,
        "core": _core.core_version(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
    }
    for mod in ("numpy", "gymnasium", "stable_baselines3", "torch", "yaml"):
        try:
            out[mod] = str(__import__(mod).__version__)
        except (ImportError, AttributeError):
            out[mod] = None
    src = Path(__file__).resolve().parent
    out["core_sha256"] = core_sha256()
    out["core_source_sha256"] = getattr(_core, "built_source_hash", lambda: None)()
    commit = _git(["rev-parse", "HEAD"], src)
    out["git_commit"] = commit or "unknown"
    status = _git(["status", "--porcelain", "--untracked-files=no"], src)
    out["git_dirty"] = bool(status) if status is not None else None
    if env_config is not None:
        blob = json.dumps(env_config, sort_keys=True).encode()
        out["env_config_sha256"] = hashlib.sha256(blob).hexdigest()
    return out


# ------------------------------------------------------------------ stale build detection
#: Source folders hashed into ``_core.built_source_hash()`` (``bindings/python/build.rs``).
_SOURCE_DIRS = ("env-core/src", "bindings/shm/src", "bindings/python/src")


def _source_files(root: Path) -> list[tuple[str, Path]]:
    out: list[tuple[str, Path]] = []
    for d in _SOURCE_DIRS:
        for dirpath, _dirs, files in os.walk(root / d):
            for f in files:
                p = Path(dirpath) / f
                if p.is_file():
                    out.append((p.relative_to(root).as_posix(), p))
    out.sort(key=lambda t: t[0].encode())
    return out


def checkout_source_hash(root: str | Path) -> str:
    """SHA-256 of the Rust sources of the extension in the checkout at ``root``, computed as
    ``bindings/python/build.rs`` does at build time (compare with
    ``aifm._core.built_source_hash()``)."""
    h = hashlib.sha256()
    for rel, p in _source_files(Path(root)):
        data = p.read_bytes()
        h.update(rel.encode() + b"\0" + f"{len(data)}\n".encode())
        h.update(data)
    return h.hexdigest()


def stale_build(root: Path, built_hash: str | None, built_mtime: float) -> bool:
    """Whether the extension built at ``built_mtime`` with ``built_hash`` is older than the
    Rust sources at ``root``. Cheap when it is current: files are hashed only if one of them
    changed after the build."""
    files = _source_files(root)
    if not files:
        return False
    if built_hash is None:  # built before the hash was embedded
        return True
    if all(p.stat().st_mtime <= built_mtime for _, p in files):
        return False
    return checkout_source_hash(root) != built_hash


def warn_if_stale() -> None:
    """Warn when running from a source checkout whose Rust sources differ from those the
    loaded ``_core`` was built from (edited without ``make develop``)."""
    root = Path(__file__).resolve().parent.parent.parent
    so = getattr(_core, "__file__", None)
    if not (root / "env-core").is_dir() or not (root / "python").is_dir() or so is None:
        return
    try:
        built = getattr(_core, "built_source_hash", None)
        stale = stale_build(root, built() if built else None, os.stat(so).st_mtime)
    except OSError:
        return
    if stale:
        warnings.warn(
            "the compiled aifm core is older than the Rust sources in this checkout: run "
            "`make develop`",
            RuntimeWarning,
            stacklevel=3,
        )
