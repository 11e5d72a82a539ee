"""Plain data for JSON and YAML: nested merging and numpy-to-Python conversion (once, for the
env configuration, the training configs and the run folders)."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np

from ._errors import ConfigError

__all__ = ["merge", "plain"]


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``over``, nested mappings merged key by key (``over`` wins). The
    result shares nothing with its inputs (values are deep copies)."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def plain(value: Any, path: str = "", *, finite: bool = True) -> Any:
    """``value`` with numpy scalars and arrays as Python numbers and lists, tuples as lists
    and paths as strings. With ``finite``, a non-finite float raises :class:`ConfigError`
    naming its key path (``path`` is the path of ``value`` itself)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, np.generic):
        value = value.item()
    elif isinstance(value, Path):
        return str(value)
    if finite and isinstance(value, float) and not np.isfinite(value):
        raise ConfigError(f"{path} = {value} is not a finite number")
    if isinstance(value, dict):
        return {
            k: plain(v, f"{path}.{k}" if path else str(k), finite=finite) for k, v in value.items()
        }
    if isinstance(value, (list, tuple)):
        return [plain(v, f"{path}[{i}]", finite=finite) for i, v in enumerate(value)]
    return value
