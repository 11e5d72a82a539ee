"""ONNX export of a policy's deterministic actor, and flying an exported policy.

:func:`to_onnx` writes an :class:`aifm.export.actor.Actor` as an ONNX graph built node by node
with the ``onnx`` package's helpers (not ``torch.onnx.export``: the graph is the actor's
documented arithmetic, the same layer list as the flat export, and does not depend on which
of torch's exporters a torch release defaults to):

* opset :data:`OPSET` (IR version :data:`IR_VERSION`); input :data:`INPUT` = ``"obs"``,
  float32 ``(batch, obs_dim)``, the **raw** observations the env returns; output
  :data:`OUTPUT` = ``"action"``, float32 ``(batch, act_dim)`` in the action bounds;
* the ``VecNormalize`` normalisation in float64 (``Cast``, ``Sub``, ``Div``, ``Clip``, then
  ``Cast`` to float32), so the network's input equals SB3's bit for bit; ``Gemm`` layers
  (``transB = 1``) with ``Tanh``/``Relu``; the output ``Max``/``Min`` clip (PPO, A2C) or
  ``Tanh`` and the rescale ``low + 0.5 (y + 1) (high - low)`` in SB3's operation order (SAC,
  TD3);
* metadata (``metadata_props``, strings): ``aifm_version``, ``format`` (:data:`FORMAT`),
  ``env_id``, ``env_kwargs`` (JSON: the run's env configuration), ``algo``, ``obs_dim``,
  ``act_dim``, ``obs_layout`` (JSON list, ``name [unit]`` per entry), ``action_layout``,
  ``normalization``, ``output``, ``source_run``, ``source_model``.

:class:`OnnxController` flies such a file through onnxruntime in :func:`aifm.evaluate.
run_episodes` (``aifm evaluate --onnx FILE``), in the same fixed blocks of
:data:`aifm.evaluate.POLICY_BLOCK` rows as a torch policy, so an episode does not depend on
the batch it runs in. Needs ``pip install 'aifm[export]'`` (onnx, onnxruntime).
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ConfigError
from .._extras import require_extra
from ..evaluation.episodes import act_in_blocks
from .actor import Actor, metadata

__all__ = [
    "FORMAT",
    "INPUT",
    "IR_VERSION",
    "OPSET",
    "OUTPUT",
    "OnnxController",
    "read_metadata",
    "save_onnx",
    "to_onnx",
]

OPSET = 17
"""ONNX opset of the exported graph (every operator it uses exists unchanged since opset 13)."""
IR_VERSION = 8
"""ONNX IR version (the one of opset 17), readable by onnxruntime ≥ 1.11."""
INPUT = "obs"
OUTPUT = "action"
FORMAT = "aifm-policy-onnx/1"
"""``format`` metadata: this module's graph layout, version 1."""


def _require(module: str) -> Any:
    require_extra("export", "the ONNX export and evaluation", module)
    return importlib.import_module(module)


def to_onnx(actor: Actor) -> Any:
    """The ``onnx.ModelProto`` of ``actor`` (see the module doc), checked by
    ``onnx.checker``."""
    onnx = _require("onnx")
    from onnx import TensorProto, helper, numpy_helper

    nodes: list[Any] = []
    inits: list[Any] = []

    def const(name: str, value: np.ndarray) -> str:
        inits.append(numpy_helper.from_array(np.asarray(value), name))
        return name

    x = INPUT
    if actor.obs_mean is not None and actor.obs_std is not None:
        c = actor.clip_obs
        nodes += [
            helper.make_node("Cast", [x], ["obs_f64"], to=TensorProto.DOUBLE),
            helper.make_node("Sub", ["obs_f64", const("obs_mean", actor.obs_mean)], ["centred"]),
            helper.make_node("Div", ["centred", const("obs_std", actor.obs_std)], ["scaled"]),
            helper.make_node(
                "Clip",
                ["scaled", const("clip_lo", np.array(-c)), const("clip_hi", np.array(c))],
                ["clipped"],
            ),
            helper.make_node("Cast", ["clipped"], ["z"], to=TensorProto.FLOAT),
        ]
        x = "z"
    last = len(actor.weights) - 1
    op = {"tanh": "Tanh", "relu": "Relu"}[actor.activation]
    for k, (w, b) in enumerate(zip(actor.weights, actor.biases, strict=True)):
        y = f"linear{k}"
        nodes.append(
            helper.make_node(
                "Gemm", [x, const(f"weight{k}", w), const(f"bias{k}", b)], [y], transB=1
            )
        )
        x = y
        if k < last:
            nodes.append(helper.make_node(op, [x], [f"hidden{k}"]))
            x = f"hidden{k}"
    low, high = actor.action_low, actor.action_high
    if actor.output == "clip":
        nodes += [
            helper.make_node("Max", [x, const("action_low", low)], ["above_low"]),
            helper.make_node("Min", ["above_low", const("action_high", high)], [OUTPUT]),
        ]
    else:  # SB3's unscale_action: low + (0.5 * (y + 1.0) * (high - low)), float32
        f32 = np.float32
        # onnxruntime's vectorised Tanh can return 1 ulp beyond ±1 (torch's does not), which
        # the rescale would carry outside the action bounds: clamp it to [−1, 1] first
        nodes += [
            helper.make_node("Tanh", [x], ["tanh_raw"]),
            helper.make_node(
                "Max", ["tanh_raw", const("minus_one", np.array(-1.0, f32))], ["tanh_lo"]
            ),
            helper.make_node(
                "Min", ["tanh_lo", const("plus_one", np.array(1.0, f32))], ["squashed"]
            ),
            helper.make_node("Add", ["squashed", const("one", np.array(1.0, f32))], ["plus1"]),
            helper.make_node("Mul", [const("half", np.array(0.5, f32)), "plus1"], ["half_y"]),
            helper.make_node("Mul", ["half_y", const("span", (high - low).astype(f32))], ["s"]),
            helper.make_node("Add", [const("action_low", low), "s"], [OUTPUT]),
        ]
    graph = helper.make_graph(
        nodes,
        f"aifm_{actor.algo}_actor",
        [helper.make_tensor_value_info(INPUT, TensorProto.FLOAT, ["batch", actor.obs_dim])],
        [helper.make_tensor_value_info(OUTPUT, TensorProto.FLOAT, ["batch", actor.act_dim])],
        initializer=inits,
    )
    model = helper.make_model(
        graph,
        opset_imports=[helper.make_opsetid("", OPSET)],
        producer_name="aifm",
        ir_version=IR_VERSION,
        doc_string=f"deterministic {actor.algo} actor for {actor.env_id} (aifm export)",
    )
    meta = metadata(actor)
    meta["format"] = FORMAT
    helper.set_model_props(model, meta)
    onnx.checker.check_model(model, full_check=True)
    return model


def save_onnx(actor: Actor, path: str | Path) -> Path:
    """Write ``actor`` to ``path`` (see :func:`to_onnx`)."""
    onnx = _require("onnx")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(to_onnx(actor), str(p))
    return p


def _session(path: str | Path) -> Any:
    ort = _require("onnxruntime")
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"ONNX file {p} does not exist")
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1  # small networks; the numbers do not depend on the machine
    opts.inter_op_num_threads = 1
    try:
        return ort.InferenceSession(str(p), opts, providers=["CPUExecutionProvider"])
    except Exception as e:  # onnxruntime raises its own classes for unreadable files
        raise ConfigError(f"{p} is not a readable ONNX model: {e}") from e


def read_metadata(path: str | Path) -> dict[str, str]:
    """The metadata of an exported policy (keys as in the module doc)."""
    meta = dict(_session(path).get_modelmeta().custom_metadata_map)
    if meta.get("format") != FORMAT:
        raise ConfigError(
            f"{path} was not written by aifm export (format {meta.get('format')!r}, "
            f"expected {FORMAT!r})"
        )
    return meta


class OnnxController:
    """An exported policy flown through onnxruntime: a controller for
    :func:`aifm.evaluate.run_episodes` (raw observations in, actions out)."""

    def __init__(self, path: str | Path, name: str | None = None) -> None:
        self.path = Path(path)
        self._sess = _session(self.path)
        self.metadata = dict(self._sess.get_modelmeta().custom_metadata_map)
        if self.metadata.get("format") != FORMAT:
            raise ConfigError(
                f"{self.path} was not written by aifm export (format "
                f"{self.metadata.get('format')!r}, expected {FORMAT!r})"
            )
        self.env_id = self.metadata["env_id"]
        self.env_kwargs: dict[str, Any] = json.loads(self.metadata.get("env_kwargs") or "{}")
        self.obs_dim = int(self.metadata["obs_dim"])
        self.name = name or f"{self.metadata.get('algo', 'policy')}_onnx"

    def start(self, n: int) -> None:
        return None

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """Actions for a batch of raw observations, in one onnxruntime call."""
        x = np.ascontiguousarray(obs, dtype=np.float32)
        if x.ndim != 2 or x.shape[1] != self.obs_dim:
            raise ConfigError(
                f"observations of shape {x.shape}: {self.path.name} takes (batch, {self.obs_dim})"
            )
        return np.asarray(self._sess.run([OUTPUT], {INPUT: x})[0], dtype=np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions in fixed blocks (:func:`aifm.evaluate.act_in_blocks`)."""
        return act_in_blocks(self.predict, np.asarray(obs, dtype=np.float32))
