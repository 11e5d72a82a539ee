"""Exception classes of aifm. Every error the package raises derives from :class:`AifmError`."""

from __future__ import annotations

__all__ = [
    "ActionError",
    "ActionTypeError",
    "AifmError",
    "ConfigError",
    "MissingDependency",
    "ResetMaskError",
    "ResetMaskTypeError",
    "ResetNeeded",
    "TrimError",
]


class AifmError(Exception):
    """Base class of all aifm errors."""


class ConfigError(AifmError, ValueError):
    """An invalid configuration or parameter: the message names the key and the valid range."""


class TrimError(ConfigError):
    """The free-flight trim found no steady level flight for the requested configuration."""


class ActionError(AifmError, ValueError):
    """An invalid action (wrong shape or dtype, non-finite value); the env is unchanged."""


class ActionTypeError(ActionError, TypeError):
    """The actions are not an array at all (e.g. ``step(0)`` on a vector env): a ``TypeError``
    as in Gymnasium's vector envs, and still an :class:`ActionError` (``ValueError``)."""


class ResetMaskError(ConfigError, AssertionError):
    """``reset(options={"reset_mask": m})`` with ``m`` of the wrong shape or without any True
    entry: a ``ValueError`` as in Gymnasium ≥ 1.3, and an ``AssertionError`` as in Gymnasium
    1.2 (which asserted); the envs are unchanged."""


class ResetMaskTypeError(ConfigError, TypeError, AssertionError):
    """``reset_mask`` that is not a numpy bool array: a ``TypeError`` as in Gymnasium ≥ 1.3
    (``AssertionError`` in 1.2); the envs are unchanged."""


class ResetNeeded(AifmError, RuntimeError):
    """``step`` was called before ``reset`` or after the episode ended."""


class MissingDependency(AifmError, ImportError):
    """An optional package a feature needs is not installed; the message names the extra
    (``pip install 'aifm[export]'``)."""
