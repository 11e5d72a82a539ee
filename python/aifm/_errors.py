"""The core exception classes under their first import path; every class lives in
:mod:`aifm.errors` (declared once, in the compiled extension's error table)."""

from __future__ import annotations

from .errors import (
    ActionError,
    ActionTypeError,
    AifmError,
    AsyncOrderError,
    ConfigError,
    MissingDependency,
    ResetMaskError,
    ResetMaskTypeError,
    ResetNeeded,
    TrimError,
)

__all__ = [
    "ActionError",
    "ActionTypeError",
    "AifmError",
    "AsyncOrderError",
    "ConfigError",
    "MissingDependency",
    "ResetMaskError",
    "ResetMaskTypeError",
    "ResetNeeded",
    "TrimError",
]
