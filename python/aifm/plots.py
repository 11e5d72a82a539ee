"""Old import path of :mod:`aifm.viz.plots` (needs matplotlib)."""

from __future__ import annotations

from .viz.plots import episode_plots, figure7, learning_curve, save_gif

__all__ = ["episode_plots", "figure7", "learning_curve", "save_gif"]
