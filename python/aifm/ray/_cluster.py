"""Old import path of :mod:`aifm.ray.cluster`."""

from __future__ import annotations

from .cluster import *  # noqa: F403
from .cluster import __all__  # noqa: F401
