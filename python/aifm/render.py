"""Old import path of :mod:`aifm.viz.renderer`; ``python -m aifm.render DIR`` still writes the
example frames (:mod:`aifm.viz.examples`)."""

from __future__ import annotations

import sys

from .viz.examples import example_frames
from .viz.raster import save_png
from .viz.renderer import ACCENT, BACKGROUND, INK, STROKE, Renderer, flap_angles_deg

__all__ = ["ACCENT", "BACKGROUND", "INK", "STROKE", "Renderer", "flap_angles_deg", "save_png"]

if __name__ == "__main__":
    for p in example_frames(sys.argv[1] if len(sys.argv) > 1 else "."):
        print(p)
