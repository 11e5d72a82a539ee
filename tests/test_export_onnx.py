"""``aifm export --format onnx`` and ``aifm evaluate --onnx``: the exported graph computes SB3's
deterministic action from raw observations (normalisation and clipping folded in) for PPO,
SAC and TD3 runs, carries its metadata, and flies the held-out seeds as the run does."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import aifm
import numpy as np
import pytest
from aifm.evaluate import TEST_SEED, PolicyController, evaluate, load_run, run_episodes
from aifm.export import export
from aifm.export.onnx import FORMAT, INPUT, OPSET, OUTPUT, OnnxController

onnx = pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

ENV = "AIFM/Heading-v0"


@pytest.fixture(scope="module")
def run(tiny_run: Path) -> Path:
    return tiny_run


@pytest.fixture(scope="module")
def exported(run: Path) -> Path:
    return export(run, run.parent / "policy.onnx", "onnx")


def _real_observations(run: Path, n: int = 1000) -> np.ndarray:
    """``n`` raw observations from episodes the run's policy flies (16 envs, held-out seeds)."""
    from aifm.vector import AifmVectorEnv

    _cfg, model, vecnorm = load_run(run)
    ctl = PolicyController.from_vecnormalize(model, vecnorm)
    venv = AifmVectorEnv("heading", num_envs=16)
    obs, _ = venv.reset(seed=TEST_SEED)
    rows = [obs]
    while sum(len(r) for r in rows) < n:
        obs, *_ = venv.step(ctl.act(obs))
        rows.append(obs)
    venv.close()
    return np.concatenate(rows)[:n]


def test_onnx_actions_equal_sb3_predict_on_1000_real_observations(
    run: Path, exported: Path
) -> None:
    obs = _real_observations(run)
    _, model, vecnorm = load_run(run)
    with open(run / "vecnormalize.pkl", "rb") as f:
        vn = pickle.load(f)
    assert vecnorm.norm_obs and vn.norm_obs  # the normalisation is part of what is tested
    want, _ = model.predict(vn.normalize_obs(obs), deterministic=True)
    sess = ort.InferenceSession(str(exported), providers=["CPUExecutionProvider"])
    got = sess.run([OUTPUT], {INPUT: obs})[0]
    assert got.dtype == np.float32 and got.shape == (1000, 2)
    err = np.abs(got - want).max()
    assert err <= 1e-5, f"max |onnx - sb3| = {err:.2e}"
    assert np.ptp(want, axis=0).min() > 1e-5  # the tiny TD3 run nearly saturates at -1
    assert np.all(np.abs(got) <= 1.0)


def test_onnx_metadata_names_the_env_layout_and_version(run: Path, exported: Path) -> None:
    m = onnx.load(str(exported))
    assert [o.version for o in m.opset_import if o.domain in ("", "ai.onnx")] == [OPSET]
    assert [i.name for i in m.graph.input] == [INPUT]
    assert [o.name for o in m.graph.output] == [OUTPUT]
    meta = {p.key: p.value for p in m.metadata_props}
    assert meta["format"] == FORMAT and meta["env_id"] == ENV
    assert meta["aifm_version"] == aifm.__version__
    layout = json.loads(meta["obs_layout"])
    assert len(layout) == int(meta["obs_dim"]) == 23
    assert layout[0].startswith("altitude") and "[m]" in layout[0]
    cfg, *_ = load_run(run)
    assert meta["algo"] == cfg["algo"]


def test_onnx_policy_flies_the_held_out_seeds_as_the_run(run: Path, exported: Path) -> None:
    seeds = list(range(TEST_SEED, TEST_SEED + 20))
    _, model, vecnorm = load_run(run)
    sb3 = run_episodes(PolicyController.from_vecnormalize(model, vecnorm), ENV, seeds)
    ox = run_episodes(OnnxController(exported), ENV, seeds)
    ok_sb3 = sum(e.success for e in sb3)
    ok_onnx = sum(e.success for e in ox)
    assert abs(ok_sb3 - ok_onnx) <= 1, (ok_sb3, ok_onnx)
    # stronger than the success count: the same episode lengths, returns within 1e-3
    assert [e.length for e in ox] == [e.length for e in sb3]
    ret = np.array([[e.ret for e in sb3], [e.ret for e in ox]])
    assert np.allclose(ret[0], ret[1], rtol=1e-3, atol=1e-3), ret


def test_onnx_controller_actions_do_not_depend_on_the_batch(exported: Path, run: Path) -> None:
    obs = _real_observations(run, 70)
    ctl = OnnxController(exported)
    whole = ctl.act(obs)
    parts = np.concatenate([ctl.act(obs[:5]), ctl.act(obs[5:40]), ctl.act(obs[40:])])
    assert whole.tobytes() == parts.tobytes()


def test_cli_export_then_evaluate_onnx(tmp_path: Path, run: Path) -> None:
    out = tmp_path / "cli.onnx"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    r = subprocess.run(
        [sys.executable, "-m", "aifm", "export", str(run), "--format", "onnx", "--out", str(out)],
        capture_output=True, text=True, env=env, timeout=300, check=False,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert out.is_file()
    rep = evaluate(controller=str(out), env_id=ENV, episodes=2, out=tmp_path / "ev",
                   plots=False, video=False)  # fmt: skip
    name = next(iter(rep["summary"]))
    assert name.endswith("_onnx") and rep["summary"][name]["episodes"] == 2
    r = subprocess.run(
        [sys.executable, "-m", "aifm", "evaluate", "--onnx", str(out), "--env", "AIFM/Cruise-v0",
         "--episodes", "1", "--no-plots", "--no-video", "--out", str(tmp_path / "bad")],
        capture_output=True, text=True, env=env, timeout=300, check=False,
    )  # fmt: skip
    assert r.returncode == 2 and "is a policy for AIFM/Heading-v0" in r.stderr


def test_export_errors_are_clear(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from aifm import ConfigError
    from aifm._errors import MissingDependency

    with pytest.raises(ConfigError, match="does not exist"):
        export(tmp_path / "nope", tmp_path / "x.onnx")
    with pytest.raises(ConfigError, match="--format 'tflite'"):
        export(tmp_path, tmp_path / "x.onnx", "tflite")
    with pytest.raises(ConfigError, match="does not exist"):
        OnnxController(tmp_path / "missing.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(ConfigError, match="not a readable ONNX model"):
        OnnxController(tmp_path / "junk.onnx")
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # as if not installed
    with pytest.raises(MissingDependency, match=r"aifm\[export\]"):
        OnnxController(tmp_path / "junk.onnx")
