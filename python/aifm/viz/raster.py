"""A small raster library on numpy: a 5x7 bitmap font, thick aliased lines and polylines,
even-odd polygon fill, rectangles and circles, and a PNG encoder (zlib + struct).

Images are H x W x 3 uint8 arrays, x to the right and y down, in pixels; colours are RGB
uint8 arrays. Lines and polylines are stamped from sampled points with a round pen, polygons
are filled by a vectorised even-odd scanline (edge crossings per row, spread by a cumulative
sum). No imaging library is needed (:mod:`aifm.viz.renderer` draws the env frames with it).
"""

from __future__ import annotations

import math
import struct
import zlib
from functools import cache, lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ConfigError

__all__ = [
    "boxed_text",
    "fill_circle",
    "fill_polygon",
    "fill_rect",
    "lerp_colors",
    "line",
    "paint",
    "polyline",
    "rect",
    "save_png",
    "text",
    "text_width",
]


# ----------------------------------------------------------------------------- bitmap font
# 5 columns x 7 rows (+ one descender row); '#' is ink.
_GLYPHS: dict[str, tuple[str, ...]] = {
    " ": ("",),
    "0": (" ### ", "#   #", "#  ##", "# # #", "##  #", "#   #", " ### "),
    "1": ("  #  ", " ##  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "),
    "2": (" ### ", "#   #", "    #", "   # ", "  #  ", " #   ", "#####"),
    "3": ("#####", "   # ", "  #  ", "   # ", "    #", "#   #", " ### "),
    "4": ("   # ", "  ## ", " # # ", "#  # ", "#####", "   # ", "   # "),
    "5": ("#####", "#    ", "#### ", "    #", "    #", "#   #", " ### "),
    "6": ("  ## ", " #   ", "#    ", "#### ", "#   #", "#   #", " ### "),
    "7": ("#####", "    #", "   # ", "  #  ", " #   ", " #   ", " #   "),
    "8": (" ### ", "#   #", "#   #", " ### ", "#   #", "#   #", " ### "),
    "9": (" ### ", "#   #", "#   #", " ####", "    #", "   # ", " ##  "),
    "A": (" ### ", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"),
    "B": ("#### ", "#   #", "#   #", "#### ", "#   #", "#   #", "#### "),
    "C": (" ### ", "#   #", "#    ", "#    ", "#    ", "#   #", " ### "),
    "D": ("###  ", "#  # ", "#   #", "#   #", "#   #", "#  # ", "###  "),
    "E": ("#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#####"),
    "F": ("#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#    "),
    "G": (" ### ", "#   #", "#    ", "# ###", "#   #", "#   #", " ####"),
    "H": ("#   #", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"),
    "I": (" ### ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "),
    "J": ("  ###", "   # ", "   # ", "   # ", "   # ", "#  # ", " ##  "),
    "K": ("#   #", "#  # ", "# #  ", "##   ", "# #  ", "#  # ", "#   #"),
    "L": ("#    ", "#    ", "#    ", "#    ", "#    ", "#    ", "#####"),
    "M": ("#   #", "## ##", "# # #", "# # #", "#   #", "#   #", "#   #"),
    "N": ("#   #", "#   #", "##  #", "# # #", "#  ##", "#   #", "#   #"),
    "O": (" ### ", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "),
    "P": ("#### ", "#   #", "#   #", "#### ", "#    ", "#    ", "#    "),
    "Q": (" ### ", "#   #", "#   #", "#   #", "# # #", "#  # ", " ## #"),
    "R": ("#### ", "#   #", "#   #", "#### ", "# #  ", "#  # ", "#   #"),
    "S": (" ####", "#    ", "#    ", " ### ", "    #", "    #", "#### "),
    "T": ("#####", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  "),
    "U": ("#   #", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "),
    "V": ("#   #", "#   #", "#   #", "#   #", "#   #", " # # ", "  #  "),
    "W": ("#   #", "#   #", "#   #", "# # #", "# # #", "# # #", " # # "),
    "X": ("#   #", "#   #", " # # ", "  #  ", " # # ", "#   #", "#   #"),
    "Y": ("#   #", "#   #", " # # ", "  #  ", "  #  ", "  #  ", "  #  "),
    "Z": ("#####", "    #", "   # ", "  #  ", " #   ", "#    ", "#####"),
    "a": ("", "", " ### ", "    #", " ####", "#   #", " ####"),
    "b": ("#    ", "#    ", "# ## ", "##  #", "#   #", "#   #", "#### "),
    "c": ("", "", " ### ", "#    ", "#    ", "#   #", " ### "),
    "d": ("    #", "    #", " ## #", "#  ##", "#   #", "#   #", " ####"),
    "e": ("", "", " ### ", "#   #", "#####", "#    ", " ### "),
    "f": ("  ## ", " #  #", " #   ", "###  ", " #   ", " #   ", " #   "),
    "g": ("", "", " ####", "#   #", "#   #", " ####", "    #", " ### "),
    "h": ("#    ", "#    ", "# ## ", "##  #", "#   #", "#   #", "#   #"),
    "i": ("  #  ", "", " ##  ", "  #  ", "  #  ", "  #  ", " ### "),
    "j": ("   # ", "", "  ## ", "   # ", "   # ", "   # ", "#  # ", " ##  "),
    "k": ("#    ", "#    ", "#  # ", "# #  ", "##   ", "# #  ", "#  # "),
    "l": (" ##  ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "),
    "m": ("", "", "## # ", "# # #", "# # #", "# # #", "# # #"),
    "n": ("", "", "# ## ", "##  #", "#   #", "#   #", "#   #"),
    "o": ("", "", " ### ", "#   #", "#   #", "#   #", " ### "),
    "p": ("", "", "#### ", "#   #", "#   #", "#### ", "#    ", "#    "),
    "q": ("", "", " ####", "#   #", "#   #", " ####", "    #", "    #"),
    "r": ("", "", "# ## ", "##  #", "#    ", "#    ", "#    "),
    "s": ("", "", " ####", "#    ", " ### ", "    #", "#### "),
    "t": (" #   ", " #   ", "###  ", " #   ", " #   ", " #  #", "  ## "),
    "u": ("", "", "#   #", "#   #", "#   #", "#  ##", " ## #"),
    "v": ("", "", "#   #", "#   #", "#   #", " # # ", "  #  "),
    "w": ("", "", "#   #", "#   #", "# # #", "# # #", " # # "),
    "x": ("", "", "#   #", " # # ", "  #  ", " # # ", "#   #"),
    "y": ("", "", "#   #", "#   #", "#   #", " ####", "    #", " ### "),
    "z": ("", "", "#####", "   # ", "  #  ", " #   ", "#####"),
    ".": ("", "", "", "", "", " ##  ", " ##  "),
    ",": ("", "", "", "", " ##  ", "  #  ", " #   "),
    "-": ("", "", "", "#####", "", "", ""),
    "+": ("", "  #  ", "  #  ", "#####", "  #  ", "  #  ", ""),
    ":": ("", " ##  ", " ##  ", "", " ##  ", " ##  ", ""),
    "°": (" ##  ", "#  # ", "#  # ", " ##  ", "", "", ""),
    "/": ("", "    #", "   # ", "  #  ", " #   ", "#    ", ""),
    "%": ("##   ", "##  #", "   # ", "  #  ", " #   ", "#  ##", "   ##"),
    "(": ("   # ", "  #  ", " #   ", " #   ", " #   ", "  #  ", "   # "),
    ")": (" #   ", "  #  ", "   # ", "   # ", "   # ", "  #  ", " #   "),
    "=": ("", "", "#####", "", "#####", "", ""),
    "<": ("    #", "   # ", "  #  ", " #   ", "  #  ", "   # ", "    #"),
    ">": ("#    ", " #   ", "  #  ", "   # ", "  #  ", " #   ", "#    "),
    "|": ("  #  ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  "),
    "±": ("", "  #  ", "#####", "  #  ", "", "#####", ""),
    "Δ": ("", "  #  ", " # # ", " # # ", "#   #", "#   #", "#####"),
    "?": (" ### ", "#   #", "    #", "   # ", "  #  ", "", "  #  "),
}
_GLYPH_W, _GLYPH_H, _ADVANCE = 5, 8, 6


@cache
def glyph(ch: str, scale: int) -> np.ndarray:
    rows = _GLYPHS.get(ch, _GLYPHS["?"])
    m = np.zeros((_GLYPH_H, _GLYPH_W), dtype=bool)
    for r, row in enumerate(rows):
        for c, px in enumerate(row):
            m[r, c] = px == "#"
    return np.repeat(np.repeat(m, scale, axis=0), scale, axis=1)


def text_width(s: str, scale: int = 1) -> int:
    """Width in pixels of ``s`` drawn at ``scale``."""
    return max(len(s) * _ADVANCE * scale - scale, 0)


@lru_cache(maxsize=1024)
def string_mask(s: str, scale: int) -> np.ndarray:
    m = np.zeros((_GLYPH_H * scale, max(len(s) * _ADVANCE * scale, 1)), dtype=bool)
    for i, ch in enumerate(s):
        if ch != " ":
            x = i * _ADVANCE * scale
            m[:, x : x + _GLYPH_W * scale] = glyph(ch, scale)
    return m[:, : max(text_width(s, scale), 1)]


def text(
    img: np.ndarray,
    x: float,
    y: float,
    s: str,
    color: np.ndarray,
    scale: int = 1,
    align: str = "left",
) -> None:
    """Draw ``s`` with its top-left (``align="left"``), top-right or top-centre at (x, y)."""
    if not s:
        return
    m = string_mask(s, scale)
    if align == "right":
        x -= m.shape[1]
    elif align == "center":
        x -= m.shape[1] / 2
    x, y = int(round(x)), int(round(y))
    h, w = img.shape[:2]
    x0, y0 = max(x, 0), max(y, 0)
    x1, y1 = min(x + m.shape[1], w), min(y + m.shape[0], h)
    if x0 < x1 and y0 < y1:
        paint(img[y0:y1, x0:x1], m[y0 - y : y1 - y, x0 - x : x1 - x], color)


# ------------------------------------------------------------------------ raster primitives
def paint(view: np.ndarray, mask: np.ndarray, color: np.ndarray) -> None:
    """``view[mask] = color``, one channel at a time (about 3x faster than broadcasting an
    RGB triple into a boolean-indexed assignment)."""
    for k in range(3):
        view[:, :, k][mask] = color[k]


@cache
def pen(width: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel offsets (dy, dx) of a round pen ``width`` pixels wide."""
    width = max(int(width), 1)
    lo, hi = -((width - 1) // 2), width // 2
    d = np.arange(lo, hi + 1)
    dy, dx = np.meshgrid(d, d, indexing="ij")
    if width >= 4:
        c = (lo + hi) / 2
        keep = (dy - c) ** 2 + (dx - c) ** 2 <= (width / 2) ** 2 + 0.25
        dy, dx = dy[keep], dx[keep]
    return dy.ravel(), dx.ravel()


def stamp(
    img: np.ndarray, xs: np.ndarray, ys: np.ndarray, color: np.ndarray, width: int = 1
) -> None:
    """Paint the pen at every (xs, ys) (pixel centres at integer coordinates); ``color`` is
    one RGB triple or one per point."""
    if xs.size == 0:
        return
    h, w = img.shape[:2]
    X, Y = np.rint(xs).astype(np.intp), np.rint(ys).astype(np.intp)
    dy, dx = pen(width)
    if dx.size > 1:
        X, Y = (X[:, None] + dx).ravel(), (Y[:, None] + dy).ravel()
        if color.ndim == 2:
            color = np.repeat(color, dx.size, axis=0)
    ok = (X >= 0) & (X < w) & (Y >= 0) & (Y < h)
    if color.ndim == 2:
        color = color[ok]
    img[Y[ok], X[ok]] = color


def sample_polyline(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points along a polyline, one per pixel along each segment's major axis:
    (x, y, segment index)."""
    d = pts[1:] - pts[:-1]
    if d.shape[0] == 1:
        n = max(int(math.ceil(float(np.abs(d).max()))), 1)
        t = np.arange(n + 1) / n
        return pts[0, 0] + d[0, 0] * t, pts[0, 1] + d[0, 1] * t, np.zeros(n + 1, dtype=np.intp)
    n = np.maximum(np.ceil(np.abs(d).max(axis=1)).astype(np.intp), 1)
    seg = np.repeat(np.arange(n.size), n)
    start = np.repeat(np.cumsum(n) - n, n)
    t = (np.arange(seg.size) - start) / n[seg]
    seg = np.append(seg, n.size - 1)
    t = np.append(t, 1.0)
    return pts[seg, 0] + d[seg, 0] * t, pts[seg, 1] + d[seg, 1] * t, seg


def polyline(
    img: np.ndarray,
    pts: np.ndarray,
    color: np.ndarray,
    width: int = 1,
    dash: float | None = None,
) -> None:
    """Draw a polyline through ``pts`` (N x 2, pixel x and y); ``color`` is one RGB triple or
    one per segment (N-1 x 3); ``dash`` draws dashes and gaps of that many pixels."""
    pts = np.asarray(pts, dtype=np.float64)
    if pts.shape[0] < 2:
        if pts.shape[0] == 1:
            stamp(img, pts[:, 0], pts[:, 1], color if color.ndim == 1 else color[:1], width)
        return
    xs, ys, seg = sample_polyline(pts)
    if color.ndim == 2:
        color = color[seg]
    if dash:
        keep = (np.arange(xs.size) // dash) % 2 == 0
        xs, ys = xs[keep], ys[keep]
        if color.ndim == 2:
            color = color[keep]
    stamp(img, xs, ys, color, width)


def line(
    img: np.ndarray,
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    color: np.ndarray,
    width: int = 1,
    dash: float | None = None,
) -> None:
    polyline(img, np.array([[x0, y0], [x1, y1]]), color, width, dash)


def fill_polygon(img: np.ndarray, pts: np.ndarray, color: np.ndarray) -> None:
    """Fill a polygon (N x 2 pixel coordinates; even-odd rule on pixel centres). Scanline
    fill: the edge crossings of every row toggle a parity that a cumulative sum spreads."""
    pts = np.asarray(pts, dtype=np.float64)
    h, w = img.shape[:2]
    xs, ys = pts[:, 0], pts[:, 1]
    x0, x1 = max(int(xs.min()) - 1, 0), min(int(xs.max()) + 2, w)
    y0, y1 = max(int(ys.min()) - 1, 0), min(int(ys.max()) + 2, h)
    if x0 >= x1 or y0 >= y1:
        return
    xa, ya = xs[:, None], ys[:, None]
    nxt = np.arange(1, xs.size + 1) % xs.size
    xb, yb = xs[nxt][:, None], ys[nxt][:, None]
    dy = yb - ya
    dy[dy == 0.0] = 1.0  # horizontal edges never cross a row
    py = np.arange(y0, y1, dtype=np.float64)[None, :]
    crosses = (ya > py) != (yb > py)  # edges x rows
    e, r = np.nonzero(crosses)
    xint = (xa + (py - ya) * ((xb - xa) / dy))[e, r]
    # a pixel centre px is right of a crossing when px >= floor(xint) + 1
    cw = x1 - x0 + 1
    col = np.minimum(np.maximum(np.floor(xint).astype(np.intp) + (1 - x0), 0), cw - 1)
    counts = np.bincount(r * cw + col, minlength=(y1 - y0) * cw).reshape(y1 - y0, cw)
    inside = (np.cumsum(counts[:, :-1], axis=1) & 1).astype(bool)
    paint(img[y0:y1, x0:x1], inside, color)


def boxed_text(
    img: np.ndarray,
    x: float,
    y: float,
    s: str,
    color: np.ndarray,
    box: np.ndarray,
    align: str = "left",
) -> None:
    """Scale-1 text on a box of colour ``box`` (stays legible over drawings)."""
    w = text_width(s)
    x0 = x - w if align == "right" else x
    fill_rect(img, x0 - 2, y - 2, x0 + w + 2, y + 9, box)
    text(img, x0, y, s, color)


def fill_circle(img: np.ndarray, cx: float, cy: float, r: float, color: np.ndarray) -> None:
    h, w = img.shape[:2]
    x0, x1 = max(int(math.floor(cx - r)), 0), min(int(math.ceil(cx + r)) + 1, w)
    y0, y1 = max(int(math.floor(cy - r)), 0), min(int(math.ceil(cy + r)) + 1, h)
    if x0 >= x1 or y0 >= y1:
        return
    py = np.arange(y0, y1)[:, None] - cy
    px = np.arange(x0, x1)[None, :] - cx
    paint(img[y0:y1, x0:x1], px * px + py * py <= r * r, color)


def fill_rect(img: np.ndarray, x0: float, y0: float, x1: float, y1: float, color: Any) -> None:
    """Fill the pixels x0 <= x < x1, y0 <= y < y1 (clipped)."""
    h, w = img.shape[:2]
    xa, xb = sorted((int(round(x0)), int(round(x1))))
    ya, yb = sorted((int(round(y0)), int(round(y1))))
    xa, xb, ya, yb = max(xa, 0), min(xb, w), max(ya, 0), min(yb, h)
    if xa < xb and ya < yb:
        img[ya:yb, xa:xb] = color


def rect(img: np.ndarray, x0: int, y0: int, x1: int, y1: int, color: np.ndarray) -> None:
    """1-pixel outline of the rectangle x0..x1-1, y0..y1-1."""
    fill_rect(img, x0, y0, x1, y0 + 1, color)
    fill_rect(img, x0, y1 - 1, x1, y1, color)
    fill_rect(img, x0, y0, x0 + 1, y1, color)
    fill_rect(img, x1 - 1, y0, x1, y1, color)


def lerp_colors(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)[:, None]
    return (a[None, :] * (1.0 - t) + b[None, :] * t + 0.5).astype(np.uint8)


# ------------------------------------------------------------------------------------ PNG
def save_png(path: str | Path, frame: np.ndarray) -> None:
    """Write an H x W x 3 uint8 frame as an RGB PNG (zlib + struct, no imaging library)."""
    a = np.ascontiguousarray(frame, dtype=np.uint8)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ConfigError(f"frame shape {a.shape} is not (H, W, 3)")
    h, w = a.shape[:2]
    raw = np.concatenate([np.zeros((h, 1), dtype=np.uint8), a.reshape(h, w * 3)], axis=1)

    def chunk(tag: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(tag + data) & 0xFFFFFFFF
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", crc)

    png = (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(raw.tobytes(), 9))
        + chunk(b"IEND", b"")
    )
    Path(path).write_bytes(png)
