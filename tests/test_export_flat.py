"""``aifm export --format flat`` and the core's dependency-free inference
(``aifm_core::rl::policy``, through ``aifm._core.MlpPolicy``): the same actions as onnxruntime
within 1e-6 for PPO (tanh, clip), SAC (ReLU, tanh squash) and TD3 runs, the documented
tensors, and clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from aifm import ConfigError, _core
from aifm.evaluate import TEST_SEED
from aifm.export import export
from aifm.export.actor import actor_from_run
from aifm.export.onnx import OnnxController

pytest.importorskip("onnxruntime")
safetensors_numpy = pytest.importorskip("safetensors.numpy")


def _observations(n: int = 1000) -> np.ndarray:
    """Raw observations of real heading episodes (PID-flown, 16 envs, held-out seeds)."""
    from aifm.evaluate import BaselineController
    from aifm.vector import AifmVectorEnv

    ctl = BaselineController("AIFM/Heading-v0")
    venv = AifmVectorEnv("heading", num_envs=16)
    obs, _ = venv.reset(seed=TEST_SEED)
    ctl.start(16)
    rows = [obs]
    while sum(len(r) for r in rows) < n:
        obs, *_ = venv.step(ctl.act(obs))
        rows.append(obs)
    venv.close()
    return np.ascontiguousarray(np.concatenate(rows)[:n], dtype=np.float32)


def test_core_inference_matches_onnxruntime_within_1e6(tiny_run: Path) -> None:
    flat = export(tiny_run, tiny_run.parent / "policy.safetensors", "flat")
    onnx_file = export(tiny_run, tiny_run.parent / "policy_flat_check.onnx", "onnx")
    obs = _observations()
    want = OnnxController(onnx_file).predict(obs)
    got = _core.MlpPolicy(str(flat)).act(obs)
    assert got.shape == want.shape == (1000, 2) and got.dtype == np.float32
    err = float(np.abs(got - want).max())
    assert err <= 1e-6, f"max |core - onnxruntime| = {err:.2e}"
    assert np.ptp(want, axis=0).min() > 1e-5  # actions vary (the tiny TD3 run nearly saturates)


def test_flat_file_holds_the_documented_tensors(tiny_run: Path) -> None:
    from safetensors import safe_open

    flat = export(tiny_run, tiny_run.parent / "layout.safetensors", "flat")
    actor = actor_from_run(tiny_run)
    t = safetensors_numpy.load_file(str(flat))
    n = len(actor.weights)
    names = {f"weight.{k}" for k in range(n)} | {f"bias.{k}" for k in range(n)}
    names |= {"obs_mean", "obs_std", "action_low", "action_high"}
    assert set(t) == names
    assert t["weight.0"].shape == (actor.weights[0].shape[0], 23)
    assert t["obs_std"].dtype == np.float64
    with safe_open(str(flat), "np") as f:
        meta = f.metadata()
    assert meta["format"] == "aifm-policy-flat/1" and meta["n_layers"] == str(n)
    assert meta["output"] == {"ppo": "clip", "sac": "tanh", "td3": "tanh"}[actor.algo]
    assert meta["activation"] == {"ppo": "tanh", "sac": "relu", "td3": "relu"}[actor.algo]
    p = _core.MlpPolicy(str(flat))
    assert (p.obs_dim, p.act_dim) == (23, 2) and p.metadata("env_id") == "AIFM/Heading-v0"


def test_bad_flat_files_are_config_errors(tmp_path: Path) -> None:
    (tmp_path / "junk.safetensors").write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{}      ")
    with pytest.raises(ConfigError, match="not an aifm flat policy"):
        _core.MlpPolicy(str(tmp_path / "junk.safetensors"))
    with pytest.raises(ConfigError, match="cannot read"):
        _core.MlpPolicy(str(tmp_path / "missing.safetensors"))


def test_a_flat_file_loads_back_into_the_actor_it_was_written_from(tiny_run: Path) -> None:
    from aifm.export.flat import load_flat
    from aifm.export.onnx import save_onnx

    flat = export(tiny_run, tiny_run.parent / "roundtrip.safetensors", "flat")
    actor, back = actor_from_run(tiny_run), load_flat(flat)
    for a, b in zip(actor.weights + actor.biases, back.weights + back.biases, strict=True):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    assert back.obs_mean is not None and actor.obs_mean is not None
    assert np.array_equal(back.obs_mean, actor.obs_mean)
    assert (back.algo, back.env_id, back.activation, back.output, back.clip_obs) == (
        actor.algo,
        actor.env_id,
        actor.activation,
        actor.output,
        actor.clip_obs,
    )
    # the ONNX graph rebuilt from the file acts as the run's own export
    obs = _observations(64)
    rebuilt = save_onnx(back, tiny_run.parent / "rebuilt.onnx")
    direct = export(tiny_run, tiny_run.parent / "direct.onnx", "onnx")
    assert np.array_equal(OnnxController(rebuilt).predict(obs), OnnxController(direct).predict(obs))
    with pytest.raises(ConfigError, match="not an aifm flat policy"):
        load_flat(tiny_run.parent / "direct.onnx")
