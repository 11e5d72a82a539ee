"""Argument checks shared by every entry point: integers, real numbers, action values.

Each check returns the value as a plain Python number or raises :class:`aifm.ConfigError`
(:class:`aifm.ActionError` for actions) naming the argument and its valid range, so a bad
argument is reported before anything changes.
"""

from __future__ import annotations

import numbers
import secrets
from collections.abc import Callable
from typing import Any

import numpy as np

from ._errors import ActionError, ConfigError

__all__ = ["SEED_MAX", "check_action_values", "check_int", "check_real", "draw_seed"]

#: Seeds are unsigned 64-bit integers.
SEED_MAX = 2**64 - 1

#: Seeds drawn for an unseeded first reset lie in 0..2**63: room for the ``s + i`` of any
#: batch (at most 2**20 envs) and shard offset, so a drawn seed can always be passed back.
DRAWN_SEED_BITS = 63


def draw_seed() -> int:
    """A seed from OS entropy (:mod:`secrets`, i.e. ``os.urandom``) in 0..2**63 - 1, for the
    first reset of an env that was given no seed (Gymnasium's convention: seed from entropy
    and record the seed drawn as ``np_random_seed``, so the run can be replayed)."""
    return secrets.randbits(DRAWN_SEED_BITS)


def check_int(name: str, value: Any, lo: int, hi: int) -> int:
    """``value`` as a Python int if it is an integer (Python or numpy, not bool) in
    ``lo..=hi``; else :class:`ConfigError` naming ``name`` and the range."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ConfigError(f"{name} = {value!r} must be an integer in {lo}..={hi}")
    v = int(value)
    if not lo <= v <= hi:
        raise ConfigError(f"{name} = {v} must be in {lo}..={hi}")
    return v


def check_real(name: str, value: Any, unit: str) -> float:
    """``value`` as a finite Python float if it is a real number (Python or numpy, not bool);
    else :class:`ConfigError` naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{name} = {value!r} must be a finite number ({unit})")
    v = float(value)
    if not np.isfinite(v):
        raise ConfigError(f"{name} = {v} must be a finite number ({unit})")
    return v


_F32_MAX = float(np.finfo(np.float32).max)


def check_action_values(a: np.ndarray, name_of: Callable[[tuple[int, ...]], str]) -> None:
    """Raise :class:`ActionError` for the first entry of ``a`` (a real array) that is not
    finite or does not fit in float32, showing the value as given (checked before the cast
    to float32, so numpy prints no overflow warning). ``name_of(index)`` names an entry."""
    if a.dtype.kind != "f":
        return  # integers are finite and (up to 2**64) within float32 range
    bad = ~np.isfinite(a) | (np.abs(a) > _F32_MAX)
    if not bad.any():
        return
    idx = tuple(int(i) for i in np.argwhere(bad)[0])
    v = a[idx]
    if np.isfinite(v):
        raise ActionError(
            f"{name_of(idx)} = {v} does not fit in float32 (|a| <= {_F32_MAX:.4g}; "
            "actions are clipped to [-1, 1])"
        )
    raise ActionError(f"{name_of(idx)} = {v} is not finite")
