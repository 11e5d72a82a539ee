"""The optional extras of aifm and the one check that every optional import goes through.

The extras are declared once, in ``pyproject.toml``'s ``[project.optional-dependencies]``
(``train``, ``sb3``, ``plot``, ``ray``, ``export``, ``dev``); an installed aifm carries them in
its package metadata (``Requires-Dist: tqdm>=4.60; extra == "train"``), which is where
:func:`extra_requirements` reads them back, so there is no second table to keep in step.

:func:`require_extra` is called before a command or module imports an optional package: when a
distribution of the extra is not installed (or a module it names does not import) it raises
:class:`aifm.MissingDependency` (an ``ImportError``) whose message names the extra::

    aifm train needs the 'train' extra: pip install 'aifm[train]' (missing: tqdm)

instead of the library's own message at some later point (stable-baselines3's "You must install
tqdm and rich in order to use the progress bar callback" once training had started).
"""

from __future__ import annotations

import importlib
import re
from importlib import metadata

from ._errors import MissingDependency

__all__ = ["extra_requirements", "require_extra"]

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
_EXTRA = re.compile(r"""extra\s*==\s*["']([^"']+)["']""")


def _normalized(name: str) -> str:
    """A distribution or extra name as PEP 503/685 compare them."""
    return re.sub(r"[-_.]+", "-", name).lower()


def extra_requirements(extra: str) -> list[str]:
    """The distributions that the installed aifm's extra ``extra`` declares, in order and once
    each (the names only: ``minari[hdf5]>=0.5`` gives ``minari``); empty when aifm runs from a
    source tree without package metadata."""
    try:
        reqs = metadata.requires("aifm") or []
    except metadata.PackageNotFoundError:
        return []
    out: list[str] = []
    for r in reqs:
        req, _, marker = r.partition(";")
        m, e = _NAME.match(req.strip()), _EXTRA.search(marker)
        if m and e and _normalized(e.group(1)) == _normalized(extra) and m.group(0) not in out:
            out.append(m.group(0))
    return out


def _installed(dist: str) -> bool:
    try:
        metadata.distribution(dist)
    except metadata.PackageNotFoundError:
        return False
    return True


def require_extra(extra: str, what: str, *modules: str) -> None:
    """Raise :class:`aifm.MissingDependency` naming ``extra`` unless every distribution of that
    aifm extra is installed and every module in ``modules`` imports (after this call, a plain
    ``import`` of them succeeds). ``what`` is what needs them (``"aifm train"``,
    ``"aifm.ray"``); the message lists what is missing."""
    missing = [d for d in extra_requirements(extra) if not _installed(d)]
    cause: ImportError | None = None
    if not missing:
        for module in modules:
            try:
                importlib.import_module(module)
            except ImportError as e:
                missing.append(module.partition(".")[0])
                cause = e
    if missing:
        raise MissingDependency(
            f"{what} needs the '{extra}' extra: pip install 'aifm[{extra}]' "
            f"(missing: {', '.join(missing)})"
        ) from cause
