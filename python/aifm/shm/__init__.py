"""Vector environments served over shared memory (iceoryx2) by ``aifm-server`` processes
(see :mod:`aifm.shm.vector`)."""

from __future__ import annotations

from typing import Any

from . import vector as _vector
from .vector import *  # noqa: F403
from .vector import __all__


def __getattr__(name: str) -> Any:
    return getattr(_vector, name)
