"""Flat weight export of a policy's deterministic actor (``aifm export --format flat``).

The file is a `safetensors <https://huggingface.co/docs/safetensors>`_ file (an 8-byte
little-endian header length, a JSON header naming each tensor's dtype, shape and byte range,
then the raw little-endian data): documented, readable without any ML runtime, and what the
Rust core's ``aifm_core::rl::policy`` module loads (``MlpPolicy::from_safetensors``).

Tensors (``k`` = 0 .. ``n_layers`` − 1, in order from the input):

==================  =======  ===================  =========================================
name                dtype    shape                meaning
==================  =======  ===================  =========================================
``weight.k``        F32      ``(out, in)``        layer ``k``: ``y = W x + b``
``bias.k``          F32      ``(out,)``
``obs_mean``        F64      ``(obs_dim,)``       normalisation (absent if none):
``obs_std``         F64      ``(obs_dim,)``       ``clip((obs - mean) / std, ±clip_obs)``,
                                                  ``std = sqrt(var + epsilon)``
``action_low``      F32      ``(act_dim,)``       action bounds
``action_high``     F32      ``(act_dim,)``
==================  =======  ===================  =========================================

Metadata (``__metadata__``, strings): ``format`` (:data:`FORMAT`), ``n_layers``,
``activation`` (``tanh`` | ``relu``, after every layer but the last), ``output`` (``clip`` |
``tanh``, see :mod:`aifm.export.actor`), ``clip_obs``, and the same descriptive keys as the
ONNX export (``aifm_version``, ``env_id``, ``env_kwargs``, ``algo``, ``obs_dim``, ``act_dim``,
``obs_layout``, ``action_layout``, ``source_run``, ``source_model``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._extras import require_extra
from .actor import Actor, metadata

__all__ = ["FORMAT", "flat_tensors", "load_flat", "save_flat"]

FORMAT = "aifm-policy-flat/1"


def flat_tensors(actor: Actor) -> dict[str, np.ndarray]:
    """The tensors of the flat file (see the module doc)."""
    out: dict[str, np.ndarray] = {}
    for k, (w, b) in enumerate(zip(actor.weights, actor.biases, strict=True)):
        out[f"weight.{k}"] = np.ascontiguousarray(w, dtype=np.float32)
        out[f"bias.{k}"] = np.ascontiguousarray(b, dtype=np.float32)
    if actor.obs_mean is not None and actor.obs_std is not None:
        out["obs_mean"] = np.ascontiguousarray(actor.obs_mean, dtype=np.float64)
        out["obs_std"] = np.ascontiguousarray(actor.obs_std, dtype=np.float64)
    out["action_low"] = np.ascontiguousarray(actor.action_low, dtype=np.float32)
    out["action_high"] = np.ascontiguousarray(actor.action_high, dtype=np.float32)
    return out


def save_flat(actor: Actor, path: str | Path) -> Path:
    """Write ``actor`` as a flat safetensors file at ``path``."""
    require_extra("export", "the flat weight export", "safetensors.numpy")
    from safetensors.numpy import save_file

    meta = metadata(actor)
    meta.update(
        format=FORMAT,
        n_layers=str(len(actor.weights)),
        clip_obs=repr(float(actor.clip_obs)),
    )
    meta.pop("normalization", None)  # said by the presence of obs_mean / obs_std
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    save_file(flat_tensors(actor), str(p), metadata=meta)
    return p


def load_flat(path: str | Path) -> Actor:
    """The :class:`~aifm.export.actor.Actor` a flat file holds (the inverse of
    :func:`save_flat`): e.g. to build its ONNX graph again with
    :func:`aifm.export.onnx.to_onnx` without the training run. A file that is not
    :data:`FORMAT` is a :class:`~aifm.ConfigError`."""
    require_extra("export", "reading a flat weight export", "safetensors.numpy")
    import json

    from safetensors import safe_open
    from safetensors.numpy import load_file

    from .._errors import ConfigError

    try:
        with safe_open(str(path), framework="numpy") as f:
            meta = f.metadata() or {}
        t = load_file(str(path))
    except Exception as e:  # safetensors' own error types differ between versions
        raise ConfigError(f"{path}: not an aifm flat policy (cannot read it: {e})") from e
    if meta.get("format") != FORMAT:
        raise ConfigError(
            f"{path}: not an aifm flat policy (format {meta.get('format')!r}, expected {FORMAT!r})"
        )
    n = int(meta["n_layers"])
    return Actor(
        algo=meta["algo"],
        env_id=meta["env_id"],
        env_kwargs=json.loads(meta["env_kwargs"]),
        weights=[t[f"weight.{k}"] for k in range(n)],
        biases=[t[f"bias.{k}"] for k in range(n)],
        activation=meta["activation"],
        output=meta["output"],
        action_low=t["action_low"],
        action_high=t["action_high"],
        obs_mean=t.get("obs_mean"),
        obs_std=t.get("obs_std"),
        clip_obs=float(meta["clip_obs"]),
        obs_names=json.loads(meta["obs_layout"]),
        source={"run": meta.get("source_run", ""), "model": meta.get("source_model", "")},
    )
