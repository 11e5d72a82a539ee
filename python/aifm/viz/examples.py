"""Example frames of every task under the baseline controller:
``python -m aifm.viz.examples DIR`` writes ``frame_<task>.png`` for each task's first id:
heading and cruise after 2 s of flight, altitude, gust and waypoints after 3 s, recovery after
1 s (the upset being flown out), tethered after 4.5 s (so its strip charts show a target
step)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import gymnasium as gym

from ..envs.baseline import Baseline
from ..envs.registry import ENV_IDS
from .raster import save_png

__all__ = ["example_frames"]

_EXAMPLE_SECONDS = {
    "tethered": 4.5,
    "cruise": 2.0,
    "heading": 2.0,
    "altitude": 3.0,
    "gust": 3.0,
    "recovery": 1.0,
    "waypoints": 3.0,
}


def example_frames(out_dir: str | Path, seed: int = 0) -> list[Path]:
    """Fly each task under the baseline controller (2 s; the tethered one 4.5 s so its
    strip charts show a target step) and save the last frame as ``frame_<task>.png``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for task, env_id in ENV_IDS.items():
        env = gym.make(env_id, render_mode="rgb_array")
        obs, _ = env.reset(seed=seed)
        ctl = Baseline(env)
        ctl.reset()
        frame: Any = env.render()
        for _ in range(int(round(_EXAMPLE_SECONDS[task] * 50))):
            obs, *_ = env.step(ctl.act(obs))
            frame = env.render()  # every step, as a video recorder does
        p = out / f"frame_{task}.png"
        save_png(p, frame)
        env.close()  # type: ignore[no-untyped-call, unused-ignore]  # Gymnasium's close is untyped
        paths.append(p)
    return paths


if __name__ == "__main__":
    for p in example_frames(sys.argv[1] if len(sys.argv) > 1 else "."):
        print(p)
