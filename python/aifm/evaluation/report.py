"""The evaluation report: one Markdown table (a column per controller), ``evaluation.json``
and the pictures of the traced episode (plots need matplotlib, imported only when asked for).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["markdown_table", "write_pictures", "write_report"]


_LABELS = {
    "success_rate": ("success rate", "%"),
    "crash_rate": ("crash rate", "%"),
}


def _unit(name: str) -> str:
    for suf, u in (
        ("_deg", "°"),
        ("_m_s", "m/s"),
        ("_s", "s"),
        ("_hz", "Hz"),
        ("_nm", "N m"),
        ("_j", "J"),
        ("_m", "m"),
    ):
        if name.endswith(suf):
            return u
    return ""


def _fmt(v: float | None, digits: int = 3) -> str:
    if v is None:
        return "–"
    if v != 0 and (abs(v) < 1e-2 or abs(v) >= 1e4):
        return f"{v:.2e}"
    if abs(v) >= 10**digits:  # 1000, not 1e+03
        return f"{v:.0f}"
    return f"{v:.{digits}g}"


def _mean_std(st: dict[str, Any]) -> str:
    """``mean ± std``; a spread at rounding level (20 s ± 3.6e-15) is written 0."""
    mean, std = st["mean"], st["std"]
    if mean is not None and std is not None and std <= 1e-9 * abs(mean):
        std = 0.0
    return f"{_fmt(mean)} ± {_fmt(std)}"


def markdown_table(summaries: dict[str, dict[str, Any]], title: str = "") -> str:
    """One Markdown table: a row per quantity, a column per controller (mean ± std)."""
    names = list(summaries)
    lines = []
    if title:
        lines += [f"### {title}", ""]
    lines.append("| quantity | " + " | ".join(names) + " |")
    lines.append("|---|" + "---|" * len(names))

    def row(label: str, cells: list[str]) -> None:
        lines.append(f"| {label} | " + " | ".join(cells) + " |")

    row("episodes", [str(summaries[n]["episodes"]) for n in names])
    for key, (label, _) in _LABELS.items():
        row(f"{label} [%]", [f"{100 * summaries[n][key]:.1f}" for n in names])
    for key, label in (("return", "return"), ("length", "length [steps]")):
        row(
            label,
            [_mean_std(summaries[n][key]) for n in names],
        )
    metrics = list(summaries[names[0]]["metrics"]) if names else []
    for m in metrics:
        if f"abs_{m}" in metrics or m == "crashed":
            continue  # the magnitude's row, the crash-rate row stand for these (in the JSON)
        u = _unit(m.removesuffix("_success"))
        label = m.replace("_success", " (successful episodes)")
        if m.startswith("abs_"):
            label = f"\\|{m.removeprefix('abs_')}\\|"
        cells = []
        for n in names:
            st = summaries[n]["metrics"].get(m, {})
            if st.get("mean") is None:
                cells.append("–")
            else:
                cells.append(_mean_std(st))
        row(f"{label}" + (f" [{u}]" if u else ""), cells)
    return "\n".join(lines) + "\n"


def write_report(out: Path, report: dict[str, Any], markdown: str) -> list[str]:
    """Write ``evaluation.md`` and ``evaluation.json`` (no NaN: missing values are null)
    under ``out``; returns their paths."""
    (out / "evaluation.md").write_text(markdown)
    with open(out / "evaluation.json", "w") as f:
        json.dump(report, f, indent=1, allow_nan=False)
    return [str(out / "evaluation.md"), str(out / "evaluation.json")]


def write_pictures(
    out: Path,
    traces: dict[str, dict[str, np.ndarray]],
    frames: list[np.ndarray],
    *,
    task: str,
    seed: int,
    run_dir: str | Path | None,
    frame_stride: int,
    plots: bool,
) -> list[str]:
    """With ``plots``, the plots of the traced episode (seed ``seed``, every controller of
    ``traces``) and the learning curve of ``run_dir``; with ``frames``, ``episode.gif`` of
    the first controller's episode (every ``frame_stride``-th step). Returns the paths."""
    if not plots and not frames:
        return []
    from ..viz import plots as P  # matplotlib: only when pictures are asked for

    files = []
    if plots:
        files += [str(p) for p in P.episode_plots(traces, task, out, seed)]
        if run_dir is not None:
            lc = P.learning_curve(Path(run_dir), out / "learning_curve.png")
            if lc is not None:
                files.append(str(lc))
    if frames:
        tt = next(iter(traces.values()))["time_s"]
        dt = float(tt[1] - tt[0]) if len(tt) > 1 else 0.02
        fps = 1.0 / (dt * max(1, frame_stride))
        files.append(str(P.save_gif(frames, out / "episode.gif", fps)))
    return files
