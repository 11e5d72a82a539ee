"""Old import path of :mod:`aifm.envs.wrappers` (``aifm.wrappers:SyncTimeLimit`` in stored
specs keeps working)."""

from __future__ import annotations

from .envs.wrappers import SyncTimeLimit, registered_wrappers

__all__ = ["SyncTimeLimit", "registered_wrappers"]
