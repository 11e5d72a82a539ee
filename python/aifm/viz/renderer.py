"""Frame renderer of the aifm environments (``render_mode="rgb_array"`` and ``"human"``).

Everything is drawn with plain numpy (no PIL, OpenCV or matplotlib in :meth:`Renderer.draw`):
aliased thick lines and polylines are stamped from sampled points, polygons are filled by a
vectorised even-odd scanline (edge crossings per row, spread by a cumulative sum), and labels
use a built-in 5x7 bitmap font.
The static parts of a frame (panels, labels, scales) are drawn once per renderer and copied,
so a 480x360 frame takes about a millisecond.

Free-flight frames (``cruise``, ``heading``) show a top-down map of the last seconds of the
trajectory with the vehicle as an arrow along its heading (and the target heading), a rear
view of the vehicle with both wings at their current flap angle, rolled by the bank angle over
a level horizon, and gauges for throttle, gearbox offset, altitude error and heading error or
airspeed. Tethered frames show the rear view large, gauges for frequency and yaw moment against
their targets and 5 s strip charts of both. The target is always drawn in the accent colour.

The drawing primitives are in :mod:`aifm.viz.raster`; ``python -m aifm.viz.examples DIR``
writes example frames (:mod:`aifm.viz.examples`).
"""

from __future__ import annotations

import math
import sys
from collections import deque
from typing import Any

import numpy as np

from .._errors import ConfigError
from .._extras import require_extra
from . import raster as R

#: Frame headline of each task the renderer draws.
_NAMES = {
    "tethered": "TETHERED",
    "cruise": "CRUISE",
    "heading": "HEADING",
    "altitude": "ALTITUDE",
    "gust": "GUST",
    "recovery": "RECOVERY",
    "waypoints": "WAYPOINTS",
}
#: Tasks with a target heading (the heading-error gauge; the others show the airspeed).
_HEADING_TASKS = ("heading", "altitude", "gust")

__all__ = ["ACCENT", "BACKGROUND", "INK", "STROKE", "Renderer", "flap_angles_deg"]

# ------------------------------------------------------------------------------- colours
BACKGROUND = np.array([255, 255, 255], dtype=np.uint8)
INK = np.array([28, 36, 52], dtype=np.uint8)  # vehicle, values, current state
ACCENT = np.array([232, 96, 20], dtype=np.uint8)  # targets
MID = np.array([120, 128, 140], dtype=np.uint8)  # labels, outlines
LIGHT = np.array([200, 205, 212], dtype=np.uint8)  # frames, trail tail
TRAIL = np.array([92, 100, 116], dtype=np.uint8)  # newest end of the trail
TRACE = np.array([170, 178, 190], dtype=np.uint8)  # instantaneous signals
GRID = np.array([234, 236, 240], dtype=np.uint8)  # map grid
STROKE = np.array([218, 226, 240], dtype=np.uint8)  # wing stroke envelope
GROUND = np.array([244, 242, 236], dtype=np.uint8)  # below the horizon

_TRAIL_S = 5.0


def flap_angles_deg(
    state: dict[str, Any],
) -> tuple[float, float, tuple[float, float], tuple[float, float]]:
    """The wing angles (right, left) and strokes ((bottom, top) right, left) in degrees, > 0
    tip up above the body's lateral axis, from an env's state: the core evaluates them on the
    env's own linkage (``wing_angle_*_rad``, ``stroke_*_rad``: linkage angle plus root
    dihedral), so they stay right when the linkage parameters are overridden."""

    def deg(key: str) -> float:
        return math.degrees(float(state.get(key, 0.0)))

    return (
        deg("wing_angle_right_rad"),
        deg("wing_angle_left_rad"),
        (deg("stroke_bottom_right_rad"), deg("stroke_top_right_rad")),
        (deg("stroke_bottom_left_rad"), deg("stroke_top_left_rad")),
    )


def _nice_ceil(x: float) -> float:
    """The smallest of 1, 2, 5 x 10^k that is >= x."""
    if x <= 0:
        return 1.0
    e = math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10.0**e >= x * (1 - 1e-9):
            return m * 10.0**e
    return 10.0 ** (e + 1)


def _finite(v: Any) -> Any:
    """A copy of a state (nested dicts, lists, numbers) with non-finite numbers set to 0."""
    if isinstance(v, float):
        return v if math.isfinite(v) else 0.0
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    if isinstance(v, (int, np.floating, np.integer)) and not isinstance(v, bool):
        return float(v) if math.isfinite(v) else 0.0
    return v


def _signed(v: float, digits: int = 0) -> str:
    """``v`` with a sign and ``digits`` decimals, never "-0"."""
    return f"{round(v, digits) + 0.0:+.{digits}f}"


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


# ---------------------------------------------------------------------------------- renderer
class _Gauge:
    """A labelled horizontal bar: fill from ``zero`` to the value, optional target marker.
    Row 1: label (left, small), value (right, large), target value (small, accent); row 2:
    the bar, with optional end labels."""

    def __init__(
        self,
        label: str,
        x0: int,
        y0: int,
        w: int,
        lo: float,
        hi: float,
        zero: float,
        scale: int,
        ends: tuple[str, str] | None = None,
    ) -> None:
        self.label, self.x0, self.y0, self.w = label, x0, y0, w
        self.lo, self.hi, self.zero, self.scale, self.ends = lo, hi, zero, scale, ends
        inset = 9 if ends else 0
        self.bx0, self.bx1 = x0 + inset, x0 + w - inset
        self.target_y = y0 + (4 * scale + 1 if scale > 1 else 9)
        self.bar_y0 = y0 + max(8 * scale, 17) + 3
        self.bar_y1 = self.bar_y0 + 4 + 3 * scale

    def px(self, v: float) -> float:
        t = (min(max(v, self.lo), self.hi) - self.lo) / (self.hi - self.lo)
        return self.bx0 + 1 + t * (self.bx1 - self.bx0 - 3)

    def draw_static(self, img: np.ndarray) -> None:
        R.text(img, self.x0, self.y0, self.label, MID, 1)
        R.rect(img, self.bx0, self.bar_y0, self.bx1, self.bar_y1, LIGHT)
        if self.lo < self.zero < self.hi:
            zx = int(round(self.px(self.zero)))
            R.fill_rect(img, zx, self.bar_y0 - 2, zx + 1, self.bar_y1 + 2, MID)
        if self.ends:
            ty = (self.bar_y0 + self.bar_y1) / 2 - 3.5
            R.text(img, self.x0, ty, self.ends[0], MID)
            R.text(img, self.x0 + self.w, ty, self.ends[1], MID, align="right")

    def draw(
        self,
        img: np.ndarray,
        value: float,
        text: str,
        target: float | None = None,
        target_text: str | None = None,
    ) -> None:
        R.text(img, self.x0 + self.w, self.y0, text, INK, self.scale, align="right")
        if target_text:
            R.text(img, self.x0, self.target_y, target_text, ACCENT, 1)
        a, b = self.px(self.zero), self.px(value)
        if abs(b - a) >= 0.5:
            R.fill_rect(img, min(a, b), self.bar_y0 + 2, max(a, b) + 1, self.bar_y1 - 2, INK)
        if target is not None:
            tx = self.px(target)
            R.fill_rect(img, tx - 1, self.bar_y0 - 3, tx + 2, self.bar_y1 + 3, ACCENT)


class Renderer:
    """Draws frames of an aifm environment: ``Renderer(task, width, height)``.

    * :meth:`draw` ``(state, trail) -> H x W x 3 uint8``: ``state`` is
      ``env.unwrapped.state()``, ``trail`` the recent positions ``[(x, y, z), ...]`` (world,
      m; the environment keeps the last 5 s).
    * :meth:`show` ``(frame)`` displays a frame in a matplotlib window (``render_mode="human"``;
      raises :class:`aifm.ConfigError` when matplotlib is not installed).
    * :meth:`close` closes the window.

    ``map_rect`` and ``rear_rect`` are the (x0, y0, x1, y1) pixel boxes of the top-down map
    (free flight only, else None) and of the rear view.
    """

    def __init__(self, task: str, width: int = 480, height: int = 360) -> None:
        if task not in _NAMES:
            raise ConfigError(f"unknown task {task!r}: expected one of {', '.join(_NAMES)}")
        if not (isinstance(width, int) and isinstance(height, int)) or width < 320 or height < 240:
            raise ConfigError(f"frame size {width}x{height} must be integers >= 320x240")
        self.task, self.width, self.height = task, width, height
        self.free_flight = task != "tethered"
        self._fig: Any = None
        self._im: Any = None
        self._history: deque[tuple[float, ...]] = deque(maxlen=400)
        self._layout()
        self._static = self._draw_static()

    # ---------------------------------------------------------------------------- layout
    def _layout(self) -> None:
        W, H = self.width, self.height
        self.s2 = 2 if H >= 300 and W >= 400 else 1  # scale of the headline text
        pad = 4
        self.header_h = 8 * self.s2 + 8
        top = self.header_h
        if self.free_flight:
            mx1 = int(W * 0.52)
            self.map_rect: tuple[int, int, int, int] | None = (pad, top, mx1, H - pad)
            rx0 = mx1 + 6
            ry1 = top + int((H - top - pad) * (0.5 if self.s2 > 1 else 0.44))
            self.rear_rect = (rx0, top, W - pad, ry1)
            gauge_box = (rx0, ry1 + 6, W - pad, H - pad)
            labels = ["throttle", "gearbox offset", "altitude error"]
            labels.append("heading error" if self.task in _HEADING_TASKS else "airspeed")
            self.chart_rects: list[tuple[int, int, int, int]] = []
        else:
            self.map_rect = None
            chart_h = int((H - top) * 0.3)
            rx1 = int(W * 0.56)
            self.rear_rect = (pad, top, rx1, H - pad - chart_h - 6)
            gauge_box = (rx1 + 8, top, W - pad, H - pad - chart_h - 6)
            labels = ["frequency", "yaw moment", "throttle", "gearbox offset"]
            cy0 = H - pad - chart_h
            half = (W - 2 * pad - 6) // 2
            self.chart_rects = [
                (pad, cy0, pad + half, H - pad),
                (pad + half + 6, cy0, W - pad, H - pad),
            ]
        gx0, gy0, gx1, gy1 = gauge_box
        step = (gy1 - gy0) / len(labels)
        # label: (low, high, zero, end labels)
        ranges: dict[str, tuple[float, float, float, tuple[str, str] | None]] = {
            "throttle": (0.0, 1.0, 0.0, None),
            "gearbox offset": (-5.0, 5.0, 0.0, ("L", "R")),
            "altitude error": (-3.0, 3.0, 0.0, None),
            "heading error": (-180.0, 180.0, 0.0, None),
            "airspeed": (2.0, 8.0, 2.0, None),
            "frequency": (3.0, 6.0, 3.0, None),
            "yaw moment": (-2.0, 2.0, 0.0, None),
        }
        self._gauges = {}
        for i, lab in enumerate(labels):
            lo, hi, zero, ends = ranges[lab]
            y = int(gy0 + i * step + 2)
            text = lab if gx1 - gx0 >= 180 else lab.split()[0]  # "gearbox", "altitude", ...
            self._gauges[lab] = _Gauge(text, gx0, y, gx1 - gx0, lo, hi, zero, self.s2, ends)

    # ------------------------------------------------------------------------ static layer
    def _draw_static(self) -> np.ndarray:
        img = np.empty((self.height, self.width, 3), dtype=np.uint8)
        img[:] = BACKGROUND
        R.fill_rect(img, 0, self.header_h - 3, self.width, self.header_h - 2, LIGHT)
        R.text(img, self.width - 4, 4, _NAMES[self.task], MID, 1, align="right")
        R.text(img, self.width - 4, 13, "AIFM", LIGHT, 1, align="right")
        if self.map_rect is not None:
            x0, y0, x1, y1 = self.map_rect
            R.rect(img, x0, y0, x1, y1, LIGHT)
        x0, y0, x1, y1 = self.rear_rect
        view = img[y0 + 1 : y1 - 1, x0 + 1 : x1 - 1]
        cx, cy, span = self._rear_geometry()
        if self.free_flight:
            R.fill_rect(view, 0, cy, view.shape[1], view.shape[0], GROUND)
            R.fill_rect(view, 0, cy, view.shape[1], cy + 1, LIGHT)
        # bank scale: ticks every 10 deg up to 60, from the vertical
        r0, r1 = span * 0.93, span * 1.0
        for deg in range(-60, 61, 10) if self.free_flight else ():
            a = math.radians(deg)
            ln = 1.0 if deg % 30 == 0 else 0.5
            R.line(
                view,
                cx + r0 * math.sin(a),
                cy - r0 * math.cos(a),
                cx + (r0 + (r1 - r0) * ln * 2) * math.sin(a),
                cy - (r0 + (r1 - r0) * ln * 2) * math.cos(a),
                MID if deg % 30 == 0 else LIGHT,
                1,
            )
        R.rect(img, x0, y0, x1, y1, LIGHT)
        for g in self._gauges.values():
            g.draw_static(img)
        for (cx0, cy0, cx1, cy1), title in zip(
            self.chart_rects, ("frequency, Hz", "yaw moment, mNm"), strict=False
        ):  # no charts in free flight
            R.rect(img, cx0, cy0, cx1, cy1, LIGHT)
            R.text(img, cx0 + 4, cy0 + 4, title, MID)
            legend = [("target", ACCENT), ("mean", INK), ("instant.", TRACE)]
            room = cx1 - cx0 - 8 - R.text_width(title + "  ")
            while legend and R.text_width(" ".join(w for w, _ in legend)) > room:
                legend.pop()
            x = cx1 - 4
            for word, col in legend:
                R.text(img, x, cy0 + 4, word, col, align="right")
                x -= R.text_width(word + "  ") - 6
        return img

    def _rear_geometry(self) -> tuple[float, float, float]:
        """Centre (in the rear view's interior) and wing length in pixels."""
        x0, y0, x1, y1 = self.rear_rect
        w, h = x1 - x0 - 2, y1 - y0 - 2
        span = min(0.42 * w, 0.62 * h)
        return w / 2, h * 0.6, span

    # ------------------------------------------------------------------------------ draw
    def draw(self, state: dict[str, Any], trail: list[tuple[float, float, float]]) -> np.ndarray:
        """Draw one frame (``height x width x 3`` uint8) of ``state`` (``env.unwrapped.state()``)
        and ``trail`` (recent world positions, oldest first)."""
        img = self._static.copy()
        state = _finite(state)
        t = float(state.get("time_s", 0.0))
        cm = state.get("cycle_mean", {}) or {}
        f_mean = float(cm.get("frequency_hz", state.get("frequency_hz", 0.0)))
        s2 = self.s2
        x = 4
        R.text(img, x, 4, f"t {t:.2f} s", INK, s2)
        x += R.text_width("t 00.00 s  ", s2)
        if self.free_flight:
            R.text(img, x, 4, f"V {float(state.get('airspeed_m_s', 0.0)):.2f} m/s", INK, s2)
            x += R.text_width("V 0.00 m/s  ", s2)
        R.text(img, x, 4, f"f {f_mean:.2f} Hz", INK, s2)
        self._draw_rear(img, state)
        if self.free_flight:
            self._draw_map(img, state, trail)
            self._draw_flight_gauges(img, state)
        else:
            self._draw_tethered_gauges(img, state, t, f_mean, cm)
        return img

    def _draw_rear(self, img: np.ndarray, state: dict[str, Any]) -> None:
        x0, y0, x1, y1 = self.rear_rect
        view = img[y0 + 1 : y1 - 1, x0 + 1 : x1 - 1]
        cx, cy, span = self._rear_geometry()
        roll = float(state.get("roll_rad", 0.0))
        th_r, th_l, stroke_r, stroke_l = flap_angles_deg(state)
        amp_r, amp_l = (stroke_r[1] - stroke_r[0]) / 2, (stroke_l[1] - stroke_l[0]) / 2
        cr, sr = math.cos(roll), math.sin(roll)

        def P(u: np.ndarray | float, v: np.ndarray | float) -> tuple[Any, Any]:
            """Body (u right, v up; px) -> view pixel, rolled (> 0 right wing down)."""
            return cx + u * cr + v * sr, cy - (-u * sr + v * cr)

        body_r = max(span * 0.075, 3.0)
        root_u, root_v = body_r * 0.5, body_r * 0.6
        # stroke envelopes
        for side, (lo, hi) in ((1.0, stroke_r), (-1.0, stroke_l)):
            a = np.radians(np.linspace(lo, hi, 14))
            u = np.concatenate([[side * root_u], side * (root_u + span * np.cos(a))])
            v = np.concatenate([[root_v], root_v + span * np.sin(a)])
            px, py = P(u, v)
            R.fill_polygon(view, np.column_stack([px, py]), STROKE)
        # sting of the tethered test bed
        if not self.free_flight:
            R.fill_rect(view, cx - 2, cy + body_r, cx + 3, view.shape[0], MID)
        # tail (horizontal stabiliser and fin), wings, fuselage
        tail = span * 0.32
        for (ua, va), (ub, vb) in (
            ((-tail, -body_r * 0.2), (tail, -body_r * 0.2)),
            ((0.0, 0.0), (0.0, span * 0.3)),
        ):
            pa, pb = P(ua, va), P(ub, vb)
            R.line(view, pa[0], pa[1], pb[0], pb[1], MID, 3)
        wing_w = max(int(round(span / 22)), 2)
        for side, th in ((1.0, th_r), (-1.0, th_l)):
            ang = math.radians(th)
            pa = P(side * root_u, root_v)
            pb = P(side * (root_u + span * math.cos(ang)), root_v + span * math.sin(ang))
            R.line(view, pa[0], pa[1], pb[0], pb[1], INK, wing_w)
            R.fill_circle(view, pb[0], pb[1], wing_w * 0.9, INK)
        R.fill_circle(view, cx, cy, body_r, INK)
        vh, vw = view.shape[:2]
        if self.free_flight:  # bank pointer on the scale
            rp = span * 0.9
            tip = P(0.0, rp)
            b1, b2 = P(-span * 0.04, rp - span * 0.08), P(span * 0.04, rp - span * 0.08)
            R.fill_polygon(view, np.array([tip, b1, b2]), INK)
            pitch = math.degrees(float(state.get("pitch_rad", 0.0)))
            R.text(
                view, vw / 2, vh - 11, f"bank {_signed(math.degrees(roll))}°", INK, align="center"
            )
            R.boxed_text(
                view, vw - 3, 3, f"pitch {_signed(pitch)}°", MID, BACKGROUND, align="right"
            )
        # titles and the stroke amplitudes (left wing on the left: seen from behind)
        wind = f"REAR VIEW, {float(state.get('airspeed_m_s', 0.0)):.0f} m/s wind"
        R.boxed_text(view, 3, 3, "REAR VIEW" if self.free_flight else wind, MID, BACKGROUND)
        if vw >= R.text_width("L ±00.0°  bank +00°  R ±00.0°") + 8 or not self.free_flight:
            R.boxed_text(view, 3, vh - 11, f"L ±{amp_l:.1f}°", MID, BACKGROUND)
            R.boxed_text(view, vw - 3, vh - 11, f"R ±{amp_r:.1f}°", MID, BACKGROUND, align="right")

    # --------------------------------------------------------------------------- map
    def _draw_map(
        self, img: np.ndarray, state: dict[str, Any], trail: list[tuple[float, float, float]]
    ) -> None:
        assert self.map_rect is not None
        x0, y0, x1, y1 = self.map_rect
        view = img[y0 + 1 : y1 - 1, x0 + 1 : x1 - 1]
        vh, vw = view.shape[:2]
        pos = [float(v) for v in state.get("position_m", (0.0, 0.0, 0.0))]
        psi = float(state.get("heading_rad", 0.0))
        pts = np.asarray(trail, dtype=np.float64).reshape(-1, 3)[:, :2]
        pts = np.vstack([pts[np.isfinite(pts).all(axis=1)], [pos[:2]]])
        # waypoints: the gates (world [m]) and how many are passed; the view holds them all
        gates = np.asarray(state.get("gates_m", []), dtype=np.float64).reshape(-1, 3)[:, :2]
        passed = int(state.get("gates_passed", 0))
        both = np.vstack([pts, gates]) if gates.size else pts
        lo, hi = both.min(axis=0), both.max(axis=0)
        centre = (lo + hi) / 2
        margin = 28.0
        ext = np.maximum(hi - lo, 1e-6)
        m_per_px = max(ext[0] / (vw - 2 * margin), ext[1] / (vh - 2 * margin), 8.0 / vw)
        # quantise the scale (about 26 % steps) so it does not breathe every frame
        m_per_px = 10 ** (math.ceil(math.log10(m_per_px) * 10 - 1e-9) / 10)
        ppm = 1.0 / m_per_px
        ox, oy = vw / 2 - centre[0] * ppm, vh / 2 + centre[1] * ppm

        def to_px(xy: np.ndarray) -> np.ndarray:
            return np.column_stack([ox + xy[:, 0] * ppm, oy - xy[:, 1] * ppm])

        # grid, every `g` metres (>= 36 px)
        g = _nice_ceil(36.0 * m_per_px)
        kx = np.arange(math.ceil(-ox / ppm / g), math.floor((vw - ox) / ppm / g) + 1)
        ky = np.arange(math.ceil((oy - vh) / ppm / g), math.floor(oy / ppm / g) + 1)
        gx = np.rint(ox + kx * g * ppm).astype(np.intp)
        gy = np.rint(oy - ky * g * ppm).astype(np.intp)
        view[:, gx[(gx >= 0) & (gx < vw)]] = GRID
        view[gy[(gy >= 0) & (gy < vh)], :] = GRID
        # gates: spheres of `gate_radius_m` (drawn at least 4 px); passed ones light, the next
        # one the accent colour, later ones outlined
        if gates.size:
            r = max(float(state.get("gate_radius_m", 2.0)) * ppm, 4.0)
            for k, (cx, cy) in enumerate(to_px(gates)):
                color = LIGHT if k < passed else ACCENT if k == passed else MID
                R.fill_circle(view, float(cx), float(cy), r, color)
                if k > passed:
                    R.fill_circle(view, float(cx), float(cy), max(r - 2.0, 1.0), BACKGROUND)
                R.text(view, int(cx + r + 2), int(cy - 4), str(k + 1), color, 1)
        # trail, fading with age
        p = to_px(pts)
        if p.shape[0] >= 2:
            age = np.linspace(0.0, 1.0, p.shape[0] - 1)
            R.polyline(view, p, R.lerp_colors(LIGHT, TRAIL, age), 2)
        vx, vy = float(p[-1, 0]), float(p[-1, 1])
        R.boxed_text(view, 3, 3, "TOP VIEW", MID, BACKGROUND)
        # target heading (waypoints: the bearing to the next gate)
        if "target_heading_rad" in state or "target_bearing_rad" in state:
            tpsi = float(state.get("target_heading_rad", state.get("target_bearing_rad", 0.0)))
            ln = min(vw, vh) * 0.3
            ex, ey = vx + ln * math.cos(tpsi), vy - ln * math.sin(tpsi)
            R.line(view, vx, vy, ex, ey, ACCENT, 2, dash=5)
            self._arrow_head(view, ex, ey, tpsi, 9.0, ACCENT)
            # label beside the middle of the line, clear of it, kept inside the map
            tw = R.text_width("target")
            nx, ny = -math.sin(tpsi), -math.cos(tpsi)  # image normal, to the line's left
            if ny > 0:
                nx, ny = -nx, -ny  # prefer above the line
            dist = abs(nx) * tw / 2 + abs(ny) * 4.5 + 4
            lx = (vx + ex) / 2 + nx * dist - tw / 2
            ly = (vy + ey) / 2 + ny * dist - 3.5
            lx = min(max(lx, 2), vw - tw - 2)
            ly = min(max(ly, 14), vh - 22)
            R.text(view, lx, ly, "target", ACCENT)
        # vehicle arrow
        c, s = math.cos(psi), math.sin(psi)
        shape = np.array([[15.0, 0.0], [-7.0, 7.5], [-3.0, 0.0], [-7.0, -7.5]])
        arrow = np.column_stack(
            [vx + shape[:, 0] * c - shape[:, 1] * s, vy - (shape[:, 0] * s + shape[:, 1] * c)]
        )
        R.fill_polygon(view, arrow, INK)
        # scale bar (bottom left) and altitude (top right)
        bar = g * ppm
        bx, by = 8, vh - 10
        R.fill_rect(view, bx, by, bx + bar, by + 3, INK)
        R.fill_rect(view, bx, by - 3, bx + 1, by + 3, INK)
        R.fill_rect(view, bx + bar - 1, by - 3, bx + bar, by + 3, INK)
        R.text(view, bx + bar + 5, by - 3, f"{g:g} m", INK)
        R.boxed_text(view, vw - 3, 3, f"altitude {pos[2]:.1f} m", INK, BACKGROUND, align="right")
        # axes hint (bottom right)
        ax, ay = vw - 22, vh - 10
        R.line(view, ax, ay, ax + 14, ay, MID, 1)
        R.line(view, ax, ay, ax, ay - 14, MID, 1)
        R.text(view, ax + 16, ay - 3, "x", MID)
        R.text(view, ax - 2, ay - 24, "y", MID)

    @staticmethod
    def _arrow_head(
        img: np.ndarray, x: float, y: float, ang: float, size: float, color: np.ndarray
    ) -> None:
        c, s = math.cos(ang), math.sin(ang)
        shape = np.array(
            [[size * 0.6, 0.0], [-size * 0.6, size * 0.55], [-size * 0.6, -size * 0.55]]
        )
        pts = np.column_stack(
            [x + shape[:, 0] * c - shape[:, 1] * s, y - (shape[:, 0] * s + shape[:, 1] * c)]
        )
        R.fill_polygon(img, pts, color)

    # ------------------------------------------------------------------------ gauges
    def _draw_flight_gauges(self, img: np.ndarray, state: dict[str, Any]) -> None:
        g = self._gauges
        thr = float(state.get("throttle", 0.0))
        g["throttle"].draw(img, thr, f"{thr * 100:3.0f} %")
        c_mm = float(state.get("offset_m", 0.0)) * 1e3
        g["gearbox offset"].draw(img, c_mm, f"{_signed(c_mm, 2)} mm")
        pos = state.get("position_m", (0.0, 0.0, 0.0))
        if "target_altitude_m" in state:
            dz = float(pos[2]) - float(state["target_altitude_m"])
            tz = float(state["target_altitude_m"])
            g["altitude error"].draw(img, dz, f"{_signed(dz, 2)} m", 0.0, f"target {tz:.1f} m")
        if self.task in _HEADING_TASKS:
            psi = float(state.get("heading_rad", 0.0))
            err = math.degrees(_wrap(float(state.get("target_heading_rad", psi)) - psi))
            tdeg = math.degrees(float(state.get("target_heading_rad", psi)))
            g["heading error"].draw(img, err, f"{_signed(err)}°", 0.0, f"target {tdeg:.0f}°")
        else:
            v = float(state.get("airspeed_m_s", 0.0))
            vt = state.get("target_airspeed_m_s")
            if vt is None:
                g["airspeed"].draw(img, v, f"{v:.2f} m/s")
            else:
                vt = float(vt)
                g["airspeed"].draw(img, v, f"{v:.2f} m/s", vt, f"target {vt:.2f} m/s")

    def _draw_tethered_gauges(
        self, img: np.ndarray, state: dict[str, Any], t: float, f_mean: float, cm: dict[str, Any]
    ) -> None:
        g = self._gauges
        f_t = float(state.get("target_frequency_hz", f_mean))
        m_mean = float(cm.get("yaw_moment_nm", state.get("yaw_moment_nm", 0.0))) * 1e3
        m_t = float(state.get("target_yaw_moment_nm", 0.0)) * 1e3
        m_inst = float(state.get("yaw_moment_nm", 0.0)) * 1e3
        g["frequency"].draw(img, f_mean, f"{f_mean:.2f} Hz", f_t, f"target {f_t:.2f}")
        g["yaw moment"].draw(
            img, m_mean, f"{_signed(m_mean, 2)} mNm", m_t, f"target {_signed(m_t, 2)}"
        )
        thr = float(state.get("throttle", 0.0))
        g["throttle"].draw(img, thr, f"{thr * 100:3.0f} %")
        c_mm = float(state.get("offset_m", 0.0)) * 1e3
        g["gearbox offset"].draw(img, c_mm, f"{_signed(c_mm, 2)} mm")
        # history for the strip charts (a new episode starts when the time goes back)
        if self._history and t < self._history[-1][0]:
            self._history.clear()
        if not self._history or t > self._history[-1][0]:
            self._history.append(
                (t, f_mean, f_t, float(state.get("frequency_hz", f_mean)), m_mean, m_t, m_inst)
            )
        hist = np.asarray(self._history, dtype=np.float64)
        hist = hist[hist[:, 0] >= t - _TRAIL_S]
        for rect, (lo, hi), cols in zip(
            self.chart_rects, ((3.0, 6.0), (-2.0, 2.0)), ((1, 2, 3), (4, 5, 6)), strict=True
        ):
            self._strip_chart(img, rect, hist, t, lo, hi, cols)

    def _strip_chart(
        self,
        img: np.ndarray,
        rect: tuple[int, int, int, int],
        hist: np.ndarray,
        t: float,
        lo: float,
        hi: float,
        cols: tuple[int, int, int],
    ) -> None:
        x0, y0, x1, y1 = rect
        view = img[y0 + 14 : y1 - 2, x0 + 1 : x1 - 1]
        vh, vw = view.shape[:2]
        left = 22

        def y_of(v: np.ndarray) -> np.ndarray:
            return 2 + (hi - np.clip(v, lo, hi)) / (hi - lo) * (vh - 5)

        R.text(view, 2, 0, f"{hi:g}", MID)
        R.text(view, 2, vh - 8, f"{lo:g}", MID)
        if lo < 0 < hi:
            zy = float(y_of(np.array([0.0]))[0])
            R.fill_rect(view, left, zy, vw, zy + 1, LIGHT)
        if hist.shape[0] == 0:
            return
        xs = left + (hist[:, 0] - (t - _TRAIL_S)) / _TRAIL_S * (vw - left - 2)
        actual, target, inst = cols[0], cols[1], cols[2]
        R.polyline(view, np.column_stack([xs, y_of(hist[:, inst])]), TRACE, 1)
        R.polyline(view, np.column_stack([xs, y_of(hist[:, target])]), ACCENT, 2)
        R.polyline(view, np.column_stack([xs, y_of(hist[:, actual])]), INK, 2)

    # ------------------------------------------------------------------------ human mode
    def show(self, frame: np.ndarray) -> None:
        """Display ``frame`` in a matplotlib window, updated in place (``render_mode="human"``)."""
        require_extra(
            "plot", "render_mode='human' (or use 'rgb_array' for the frames)", "matplotlib.pyplot"
        )
        import matplotlib.pyplot as plt

        if self._fig is None or not plt.fignum_exists(self._fig.number):
            plt.ion()
            dpi = 100
            self._fig = plt.figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi)
            ax = self._fig.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_axis_off()
            self._im = ax.imshow(frame, interpolation="nearest")
            manager = getattr(self._fig.canvas, "manager", None)
            if manager is not None:
                manager.set_window_title(f"aifm {self.task}")
            plt.show(block=False)
        else:
            self._im.set_data(frame)
        plt.pause(0.001)

    def close(self) -> None:
        """Close the window of :meth:`show` (if any)."""
        if self._fig is not None:
            plt = sys.modules.get("matplotlib.pyplot")
            if plt is not None:
                plt.close(self._fig)
            self._fig = None
            self._im = None
        self._history.clear()
