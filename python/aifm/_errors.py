"""Exception classes of aifm. Every error the package raises derives from :class:`AifmError`."""

from __future__ import annotations

__all__ = ["AifmError", "ConfigError", "TrimError", "ActionError", "ResetNeeded"]


class AifmError(Exception):
    """Base class of all aifm errors."""


class ConfigError(AifmError, ValueError):
    """An invalid configuration or parameter: the message names the key and the valid range."""


class TrimError(ConfigError):
    """The free-flight trim found no steady level flight for the requested configuration."""


class ActionError(AifmError, ValueError):
    """An invalid action (wrong shape or dtype, non-finite value); the env is unchanged."""


class ResetNeeded(AifmError, RuntimeError):
    """``step`` was called before ``reset`` or after the episode ended."""
