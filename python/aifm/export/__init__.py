"""Trained policies leave Python: ``aifm export RUN_DIR --format onnx|flat --out FILE``.

* :mod:`aifm.export.actor`: the deterministic actor of a run (normalisation, MLP layers,
  output transform) read from stable-baselines3 once;
* :mod:`aifm.export.onnx`: the ONNX graph of it, and :class:`~aifm.export.onnx.OnnxController`
  to fly one through onnxruntime (``aifm evaluate --onnx FILE``);
* :mod:`aifm.export.flat`: a safetensors file of the same arrays for dependency-free inference
  (the Rust core's ``aifm_core::rl::policy``).

Needs ``pip install 'aifm[export]'`` (onnx, onnxruntime, safetensors); imports of this package
do not import them.
"""

from __future__ import annotations

from pathlib import Path

from .._errors import ConfigError

__all__ = ["FORMATS", "export"]

FORMATS = ("onnx", "flat")


def export(run_dir: str | Path, out: str | Path, fmt: str = "onnx", model: str = "best") -> Path:
    """Export the deterministic actor of the run folder ``run_dir`` (``model``: ``best``,
    ``final`` or a ``.zip`` in it) as ``fmt`` (``onnx`` or ``flat``) to ``out``."""
    from .actor import actor_from_run

    if fmt not in FORMATS:
        raise ConfigError(f"--format {fmt!r}: expected one of {', '.join(FORMATS)}")
    actor = actor_from_run(run_dir, model)
    if fmt == "onnx":
        from .onnx import save_onnx

        return save_onnx(actor, out)
    from .flat import save_flat

    return save_flat(actor, out)
