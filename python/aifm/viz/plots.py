"""Plots of evaluations, learning curves and the tethered study (matplotlib, Agg backend), and
a small GIF writer (Pillow, which matplotlib depends on).

Conventions: time in seconds, angles in degrees, positions in metres in the world frame (x, y
horizontal, z up; heading > 0 nose left), moments in mN m, gearbox offset in mm (> 0 toward
the right wing). When several controllers are compared, each gets one colour on every panel
and the target (where there is one) is drawn dashed in black.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only; imported where plots are asked for (not by aifm itself)

import matplotlib.pyplot as plt
import numpy as np
from PIL import Image

__all__ = ["episode_plots", "figure7", "learning_curve", "save_gif"]

_COLORS = ("#1f5fa8", "#e0601a", "#2a9d55", "#8a3ea8", "#b02a37")


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _deg(x: np.ndarray) -> np.ndarray:
    return np.degrees(x)


def _unwrap_deg(x: np.ndarray) -> np.ndarray:
    return np.degrees(np.unwrap(x))


def episode_plots(
    traces: dict[str, dict[str, np.ndarray]], task: str, out: Path, seed: int
) -> list[Path]:
    """The plots of one episode (same seed for every controller in ``traces``): free flight
    ``trajectory.png`` (top view and altitude), ``attitude.png`` (roll, pitch, heading,
    airspeed), ``actions.png``, ``forces.png``; tethered ``tracking.png`` (frequency and yaw
    moment against their targets), ``actions.png``, ``forces.png``."""
    out = Path(out)
    files: list[Path] = []
    items = list(traces.items())
    suffix = f"seed {seed}"
    if task != "tethered":
        fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
        for k, (name, t) in enumerate(items):
            c = _COLORS[k % len(_COLORS)]
            p = t["position_m"]
            ax[0].plot(p[:, 0], p[:, 1], color=c, label=name)
            ax[0].plot(p[0, 0], p[0, 1], "o", color=c, ms=5)
            ax[0].plot(p[-1, 0], p[-1, 1], "s", color=c, ms=5)
            ax[1].plot(t["time_s"], p[:, 2], color=c, label=name)
        t0 = items[0][1]
        if "target_altitude_m" in t0:
            ax[1].plot(t0["time_s"], t0["target_altitude_m"], "k--", lw=1, label="target")
        if "target_heading_rad" in t0:
            p = t0["position_m"]
            psi = float(t0["target_heading_rad"][0])
            span = max(float(np.ptp(p[:, 0])), float(np.ptp(p[:, 1])), 5.0) * 0.4
            ax[0].plot(
                [p[0, 0], p[0, 0] + span * math.cos(psi)],
                [p[0, 1], p[0, 1] + span * math.sin(psi)],
                "k--",
                lw=1.2,
                label="target heading",
            )
        ax[0].set(xlabel="x [m]", ylabel="y [m]", title=f"top view ({suffix}; o start, □ end)")
        ax[0].set_aspect("equal", adjustable="datalim")
        ax[1].set(xlabel="time [s]", ylabel="altitude [m]", title="altitude")
        for a in ax:
            a.grid(alpha=0.3)
            a.legend(fontsize=8)
        files.append(_save(fig, out / "trajectory.png"))

        fig, ax = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
        for k, (name, t) in enumerate(items):
            c = _COLORS[k % len(_COLORS)]
            tt = t["time_s"]
            ax[0, 0].plot(tt, _deg(t["roll_rad"]), color=c, lw=0.6, alpha=0.5)
            if "mean_roll_rad" in t:
                ax[0, 0].plot(tt, _deg(t["mean_roll_rad"]), color=c, label=f"{name} (cycle mean)")
            ax[0, 1].plot(tt, _deg(t["pitch_rad"]), color=c, lw=0.6, alpha=0.5)
            if "mean_pitch_rad" in t:
                ax[0, 1].plot(tt, _deg(t["mean_pitch_rad"]), color=c, label=f"{name} (cycle mean)")
            ax[1, 0].plot(tt, _unwrap_deg(t["heading_rad"]), color=c, label=name)
            ax[1, 1].plot(tt, t["airspeed_m_s"], color=c, lw=0.6, alpha=0.5)
            if "mean_airspeed_m_s" in t:
                ax[1, 1].plot(tt, t["mean_airspeed_m_s"], color=c, label=f"{name} (cycle mean)")
        if "target_heading_rad" in t0:
            h0 = _unwrap_deg(t0["heading_rad"])[0]
            tgt = _deg(t0["target_heading_rad"])
            tgt = tgt + 360.0 * np.round((h0 - tgt[0]) / 360.0) if len(tgt) else tgt
            # draw the target on the branch the vehicle turns to
            err0 = (tgt[0] - h0 + 180.0) % 360.0 - 180.0
            ax[1, 0].plot(t0["time_s"], h0 + err0 + (tgt - tgt[0]), "k--", lw=1, label="target")
        ax[0, 0].set(ylabel="roll [°] (> 0 right wing down)", title="roll")
        ax[0, 1].set(ylabel="pitch [°] (> 0 nose up)", title="pitch")
        ax[1, 0].set(xlabel="time [s]", ylabel="heading [°] (> 0 nose left)", title="heading")
        ax[1, 1].set(xlabel="time [s]", ylabel="airspeed [m/s]", title="airspeed")
        for a in ax.flat:
            a.grid(alpha=0.3)
            a.legend(fontsize=7)
        fig.suptitle(f"attitude ({suffix}); thin: instantaneous")
        files.append(_save(fig, out / "attitude.png"))
    else:
        fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
        t0 = items[0][1]
        for k, (name, t) in enumerate(items):
            c = _COLORS[k % len(_COLORS)]
            ax[0].plot(
                t["time_s"], t.get("mean_frequency_hz", t["frequency_hz"]), color=c, label=name
            )
            ax[1].plot(
                t["time_s"],
                1e3 * t.get("mean_yaw_moment_nm", t["yaw_moment_nm"]),
                color=c,
                label=name,
            )
        if "target_frequency_hz" in t0:
            ax[0].plot(t0["time_s"], t0["target_frequency_hz"], "k--", lw=1, label="target")
        if "target_yaw_moment_nm" in t0:
            ax[1].plot(t0["time_s"], 1e3 * t0["target_yaw_moment_nm"], "k--", lw=1, label="target")
        ax[0].set(ylabel="cycle-mean frequency [Hz]", title=f"tracking ({suffix})")
        ax[1].set(xlabel="time [s]", ylabel="cycle-mean yaw moment [mN m]")
        for a in ax:
            a.grid(alpha=0.3)
            a.legend(fontsize=8)
        files.append(_save(fig, out / "tracking.png"))

    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for k, (name, t) in enumerate(items):
        c = _COLORS[k % len(_COLORS)]
        tt = t["time_s"]
        ax[0].plot(
            tt,
            5.0 * t["action"][:, 0],
            color=c,
            lw=0.7,
            alpha=0.6,
            label=f"{name} command (a0 × 5 mm)",
        )
        ax[0].plot(tt, 1e3 * t["offset_m"], color=c, label=f"{name} offset c")
        ax[1].plot(
            tt,
            (t["action"][:, 1] + 1.0) / 2.0,
            color=c,
            lw=0.7,
            alpha=0.6,
            label=f"{name} command ((a1 + 1) / 2)",
        )
        ax[1].plot(tt, t["throttle"], color=c, label=f"{name} throttle")
    ax[0].set(ylabel="gearbox offset [mm] (> 0 right)", title=f"actions ({suffix})")
    ax[1].set(xlabel="time [s]", ylabel="ESC duty [-]")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    files.append(_save(fig, out / "actions.png"))

    fig, ax = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for k, (name, t) in enumerate(items):
        c = _COLORS[k % len(_COLORS)]
        tt = t["time_s"]
        ax[0, 0].plot(tt, 1e3 * t["yaw_moment_nm"], color=c, lw=0.5, alpha=0.4)
        if "mean_yaw_moment_nm" in t:
            ax[0, 0].plot(tt, 1e3 * t["mean_yaw_moment_nm"], color=c, label=f"{name} cycle mean")
        ax[0, 1].plot(tt, 1e3 * t["roll_moment_nm"], color=c, lw=0.6, label=name)
        ax[1, 0].plot(tt, t["frequency_hz"], color=c, lw=0.6, alpha=0.5)
        if "mean_frequency_hz" in t:
            ax[1, 0].plot(tt, t["mean_frequency_hz"], color=c, label=f"{name} cycle mean")
        ax[1, 1].plot(tt, t["battery_power_w"], color=c, lw=0.6, label=name)
    ax[0, 0].set(ylabel="wing yaw moment [mN m] (> 0 nose left)", title="yaw moment")
    ax[0, 1].set(ylabel="wing roll moment [mN m] (> 0 right down)", title="roll moment")
    ax[1, 0].set(xlabel="time [s]", ylabel="flapping frequency [Hz]", title="frequency")
    ax[1, 1].set(xlabel="time [s]", ylabel="battery power [W]", title="power")
    for a in ax.flat:
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(f"wing moments and power ({suffix}); sampled at the control rate")
    files.append(_save(fig, out / "forces.png"))
    return files


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    out: dict[str, np.ndarray] = {}
    for k in rows[0]:
        vals = []
        for r in rows:
            try:
                vals.append(float(r[k]))
            except (TypeError, ValueError):
                vals.append(np.nan)
        out[k] = np.array(vals)
    return out


def learning_curve(run_dir: Path, path: Path) -> Path | None:
    """Success rate and return against environment steps: the periodic evaluations on the
    validation seeds (``evaluations.csv``), the training episodes (``progress.csv``) and the
    baseline on the validation seeds (``baseline_eval.json``) as a dashed line. None if the
    run has neither file."""
    ev = _read_csv(run_dir / "evaluations.csv") if (run_dir / "evaluations.csv").exists() else {}
    pr = _read_csv(run_dir / "progress.csv") if (run_dir / "progress.csv").exists() else {}
    if not ev and not pr:
        return None
    base = None
    if (run_dir / "baseline_eval.json").exists():
        base = json.loads((run_dir / "baseline_eval.json").read_text())
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    if pr and "time/total_timesteps" in pr:
        x = pr["time/total_timesteps"]
        if "rollout/success_rate" in pr:
            ax[0].plot(
                x,
                100 * pr["rollout/success_rate"],
                color=_COLORS[1],
                alpha=0.7,
                label="training episodes",
            )
        if "rollout/ep_rew_mean" in pr:
            ax[1].plot(
                x, pr["rollout/ep_rew_mean"], color=_COLORS[1], alpha=0.7, label="training episodes"
            )
    if ev:
        ax[0].plot(
            ev["timesteps"],
            100 * ev["success_rate"],
            "o-",
            color=_COLORS[0],
            label="evaluation (validation seeds)",
        )
        ax[1].plot(
            ev["timesteps"],
            ev["mean_return"],
            "o-",
            color=_COLORS[0],
            label="evaluation (validation seeds)",
        )
    if base:
        ax[0].axhline(100 * base["success_rate"], color="k", ls="--", lw=1, label="PID baseline")
        ax[1].axhline(base["return"]["mean"], color="k", ls="--", lw=1, label="PID baseline")
    ax[0].set(xlabel="environment steps", ylabel="success rate [%]", ylim=(-3, 103))
    ax[1].set(xlabel="environment steps", ylabel="episode return")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(f"learning curve: {run_dir.name}")
    return _save(fig, path)


def save_gif(frames: Sequence[np.ndarray], path: Path, fps: float) -> Path:
    """Write H×W×3 uint8 frames as a looping GIF at ``fps`` frames per second."""
    if not frames:
        raise ValueError("no frames to write")
    imgs = []
    for f in frames:
        a = np.asarray(f)
        if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3:
            raise ValueError(f"frames must be H×W×3 uint8, got {a.dtype} {a.shape}")
        imgs.append(Image.fromarray(a).quantize(colors=64, method=Image.Quantize.MEDIANCUT))
    duration = max(20, int(round(1000.0 / fps)))
    imgs[0].save(
        path, save_all=True, append_images=imgs[1:], duration=duration, loop=0, optimize=False
    )
    return Path(path)


def figure7(
    results: Sequence[tuple[float, dict[str, Any], dict[str, np.ndarray]]],
    path: Path,
    title: str = "",
) -> Path:
    """The seed paper's Figure 7 from our model: one column per gearbox offset ``c`` and five
    rows against the crank angle q1 (90-450°: start of the downstroke to the end of the
    upstroke): (a-c) wing angles q4 (right) and q7 (left) and their rates, (d-f) per-wing
    lift, (g-i) per-wing thrust, (j-l) roll moment, (m-o) crank (motor) torque.

    ``results`` holds ``(c_mm, means, samples)`` per offset (see :func:`aifm.sim.tethered`)."""
    n = len(results)
    fig, ax = plt.subplots(5, n, figsize=(4.2 * n, 14), sharex=True, squeeze=False)
    letters = "abcdefghijklmno"
    right, left = _COLORS[0], _COLORS[1]
    rows_lim: list[list[float]] = [[np.inf, -np.inf] for _ in range(5)]
    twins: list[Any] = []
    for j, (c, means, s) in enumerate(results):
        q1 = s["crank_deg"]
        a = ax[:, j]
        a[0].plot(q1, s["q4_deg"], color=right, label="q4 (right)")
        a[0].plot(q1, s["q7_deg"], color=left, label="q7 (left)")
        if "q4_rate_deg_s" in s:
            tw = a[0].twinx()
            twins.append(tw)
            tw.plot(q1, s["q4_rate_deg_s"], color=right, ls=":", lw=1)
            tw.plot(q1, s["q7_rate_deg_s"], color=left, ls=":", lw=1)
            tw.set_ylabel("rate [°/s] (dotted)", fontsize=8)
        a[1].plot(q1, s["lift_right_n"], color=right, label="right")
        a[1].plot(q1, s["lift_left_n"], color=left, label="left")
        a[2].plot(q1, 1e3 * s["thrust_right_n"], color=right, label="right")
        a[2].plot(q1, 1e3 * s["thrust_left_n"], color=left, label="left")
        a[3].plot(q1, 1e3 * s["roll_moment_nm"], color="k", label="net M_x")
        a[4].plot(q1, 1e3 * s["crank_torque_nm"], color="k", label="crank torque")
        lr, ll = means.get("lift_right_n"), means.get("lift_left_n")
        tr, tl = means.get("thrust_right_n"), means.get("thrust_left_n")
        notes = [
            f"Φ R/L {means.get('amplitude_right_deg', np.nan):.1f}/"
            f"{means.get('amplitude_left_deg', np.nan):.1f}°",
            f"mean L R/L {lr:.4f}/{ll:.4f} N" if lr is not None else "",
            f"mean T R/L {1e3 * tr:.2f}/{1e3 * tl:.2f} mN"
            if tr is not None and tl is not None
            else "",
            f"mean M_x {1e3 * means.get('roll_moment_nm', np.nan):.3f} mN m",
            f"mean τ {1e3 * means.get('crank_torque_mean_nm', np.nan):.2f} mN m, "
            f"peak {1e3 * means.get('crank_torque_peak_nm', np.nan):.2f}",
        ]
        rows_txt = [notes[0], notes[1], notes[2], notes[3], notes[4]]
        for i in range(5):
            a[i].set_title(
                f"({letters[3 * i + j] if n == 3 else letters[i]}) c = {c:+g} mm", fontsize=10
            )
            a[i].text(
                0.02,
                0.96,
                rows_txt[i],
                transform=a[i].transAxes,
                fontsize=7.5,
                va="top",
                bbox={"fc": "white", "alpha": 0.7, "lw": 0},
            )
            a[i].grid(alpha=0.3)
            for line in a[i].get_lines():
                y = line.get_ydata()
                rows_lim[i][0] = min(rows_lim[i][0], float(np.nanmin(y)))
                rows_lim[i][1] = max(rows_lim[i][1], float(np.nanmax(y)))
            a[i].axvline(270, color="0.6", lw=0.8, ls="--")
        a[0].legend(fontsize=7, loc="lower right")
        a[1].legend(fontsize=7, loc="lower right")
        a[-1].set_xlabel("crank angle q1 [°]")
        a[-1].set_xticks([90, 180, 270, 360, 450])
    labels = [
        "wing angle [°]",
        "lift [N]",
        "thrust [mN]",
        "roll moment [mN m]",
        "crank torque [mN m]",
    ]
    for i in range(5):
        ax[i, 0].set_ylabel(labels[i])
        lo, hi = rows_lim[i]
        pad = 0.08 * (hi - lo if hi > lo else 1.0)
        for j in range(n):
            ax[i, j].set_ylim(lo - pad, hi + pad * 3)
    if twins:
        lo = min(t.get_ylim()[0] for t in twins)
        hi = max(t.get_ylim()[1] for t in twins)
        for t in twins:
            t.set_ylim(lo, hi)
    fig.suptitle(title or "Figure 7 (seed paper) from the aifm model: tethered, per crank cycle")
    return _save(fig, path)
