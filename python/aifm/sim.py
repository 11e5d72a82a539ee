"""Python entry to the core's tethered test bed (``aifm sim tethered``): the seed paper's
Figure 7 from our model.

The vehicle is held fixed in a uniform airflow ``speed`` [m/s] with its flapping axis pitched
``theta_a_deg`` nose-up, the crank at a constant ``frequency`` [Hz] (the paper's case, 4 Hz by
default) or driven by the motor at ``throttle``, and the gearbox at each offset ``c`` [mm]
(> 0 toward the right wing). After ``settle`` seconds the last of ``cycles`` crank cycles is
sampled every 1° of crank angle q1 from 90° (start of the downstroke) to 450° (end of the
upstroke). Forces are in wind axes as in the paper (thrust along the flight direction, lift
normal to it in each wing's flapping plane); moments about the centre of the hinge line, FLU
(``M_x > 0`` right wing down).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import _core
from ._extras import require_extra
from .config import read_config_file, to_json

__all__ = ["STUDY_DEFAULTS", "tethered", "tethered_figure7"]

#: The seed paper's study settings, declared once in the core (``TetheredStudy::default``):
#: ``offsets_mm`` (+5, 0, -5: the paper's column order), ``speed`` [m/s], ``theta_a_deg``,
#: ``drive`` (``{"frequency": 4.0}``), ``cycles``, ``settle`` [s]. Every ``None`` argument
#: below, and every default of ``aifm sim tethered``, is taken from here.
STUDY_DEFAULTS: dict[str, Any] = json.loads(_core.tethered_study_defaults())


def _params_json(params_file: str | Path | None) -> str | None:
    if params_file is None:
        return None
    return to_json(read_config_file(params_file))


def tethered(
    offsets_mm: Sequence[float] | None = None,
    speed: float | None = None,
    theta_a_deg: float | None = None,
    frequency: float | None = None,
    throttle: float | None = None,
    cycles: int | None = None,
    settle: float | None = None,
    params_file: str | Path | None = None,
) -> list[tuple[float, dict[str, Any], dict[str, np.ndarray]]]:
    """Run the tethered study: per offset ``(c_mm, means, samples)``. ``means`` are the cycle
    means (amplitudes, per-wing lift and thrust [N], moments [N m], crank torque, frequency,
    power...); ``samples`` arrays over the crank angle (``crank_deg``, ``q4_deg``/``q7_deg``
    right/left wing angles, ``lift_right_n``... ``crank_torque_nm``), plus the wing-angle rates
    ``q4_rate_deg_s``/``q7_rate_deg_s`` (dq/dq1 × the mean crank rate 2π f). ``None`` takes
    :data:`STUDY_DEFAULTS`; the core checks every value (offsets within the actuator travel in
    mm, ``cycles`` in 1..=1000, ``settle`` in [0, 60] s) and raises :class:`aifm.ConfigError`."""
    offs = None if offsets_mm is None else [float(c) for c in offsets_mm]
    raw = _core.tethered_study(
        offs,
        speed,
        theta_a_deg,
        frequency,
        throttle,
        None if cycles is None else int(cycles),
        None if settle is None else float(settle),
        _params_json(params_file),
    )
    out = []
    for c, (means_json, samples) in zip(
        STUDY_DEFAULTS["offsets_mm"] if offs is None else offs, raw, strict=True
    ):
        means = json.loads(means_json)
        s = {k: np.asarray(v, dtype=np.float64) for k, v in samples.items()}
        omega_deg = 360.0 * float(means["frequency_hz"])
        for q in ("q4", "q7"):
            if f"{q}_deg" in s:
                s[f"{q}_rate_deg_s"] = np.gradient(s[f"{q}_deg"], s["crank_deg"]) * omega_deg
        out.append((c, means, s))
    return out


def tethered_figure7(
    out: str | Path = "runs/tethered",
    offsets_mm: Sequence[float] | None = None,
    speed: float | None = None,
    theta_a_deg: float | None = None,
    frequency: float | None = None,
    throttle: float | None = None,
    cycles: int | None = None,
    settle: float | None = None,
    params_file: str | Path | None = None,
) -> list[Path]:
    """Write ``figure7.png`` (the paper's 5 × 3 panel layout, one column per offset),
    ``means.json`` (cycle means per offset) and ``samples_c<c>mm.csv`` (one row per degree of
    crank angle) under ``out``. Returns the files written. ``None`` takes
    :data:`STUDY_DEFAULTS`."""
    require_extra("plot", "aifm sim tethered (figure7.png)")
    from .viz.plots import figure7  # matplotlib: only for the figure

    res = tethered(offsets_mm, speed, theta_a_deg, frequency, throttle, cycles, settle, params_file)
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    d = STUDY_DEFAULTS
    speed = d["speed"] if speed is None else speed
    theta_a_deg = d["theta_a_deg"] if theta_a_deg is None else theta_a_deg
    cycles = d["cycles"] if cycles is None else cycles
    settle = d["settle"] if settle is None else settle
    if throttle is None and frequency is None:
        frequency = d["drive"].get("frequency")
        throttle = d["drive"].get("throttle")
    drive = f"throttle {throttle}" if throttle is not None else f"{frequency:g} Hz"
    title = (
        f"aifm tethered model, U = {speed:g} m/s, θa = {theta_a_deg:g}°, {drive} "
        "(seed paper Fig. 7 layout)"
    )
    files.append(figure7(res, outp / "figure7.png", title))
    meta = {
        "speed_m_s": speed,
        "theta_a_deg": theta_a_deg,
        "frequency_hz": frequency,
        "throttle": throttle,
        "cycles": cycles,
        "settle_s": settle,
        "params_file": str(params_file) if params_file else None,
        "offsets": [{"offset_mm": c, **m} for c, m, _ in res],
    }
    (outp / "means.json").write_text(json.dumps(meta, indent=1))
    files.append(outp / "means.json")
    for c, _m, s in res:
        p = outp / f"samples_c{c:+g}mm.csv"
        keys = list(s)
        with open(p, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(keys)
            for row in zip(*(s[k] for k in keys), strict=True):
                w.writerow([f"{v:.9g}" for v in row])
        files.append(p)
    return files
