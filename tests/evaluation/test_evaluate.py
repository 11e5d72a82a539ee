"""``aifm evaluate`` (API and CLI): deterministic metrics on fixed seeds, the PID baseline for
every task, policy-vs-baseline reports, plots and GIF; ``aifm sim tethered`` (Figure 7)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import aifm
import numpy as np
import pytest
from aifm import ConfigError
from aifm.evaluation.controllers import BaselineController
from aifm.evaluation.episodes import TEST_SEED, Episode, run_episodes, summarize
from aifm.evaluation.evaluate import evaluate
from aifm.evaluation.report import markdown_table
from aifm.training.train import train

SHORT = {"max_episode_steps": 60}
HAS_RENDER = importlib.util.find_spec("aifm.viz.renderer") is not None


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "aifm", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
        check=False,
    )


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny trained run (PPO on AIFM/Heading-v0, 60-step episodes)."""
    out = tmp_path_factory.mktemp("runs") / "ppo"
    train(
        "ppo",
        "AIFM/Heading-v0",
        n_envs=2,
        timesteps=512,
        seed=0,
        out=out,
        hyperparams={"n_steps": 64, "batch_size": 64, "n_epochs": 1, "env_kwargs": SHORT},
        eval_freq=256,
        eval_episodes=2,
        checkpoint_freq=0,
        progress_bar=False,
        verbose=0,
    )
    return out


@pytest.mark.parametrize("env_id", list(aifm.ENV_IDS.values()))
def test_pid_report_for_every_task(tmp_path: Path, env_id: str) -> None:
    rep = evaluate(controller="pid", env_id=env_id, episodes=3, env_kwargs=SHORT,
                   out=tmp_path, frame_stride=10)  # fmt: skip
    s = rep["summary"]["pid"]
    assert s["episodes"] == 3 and 0.0 <= s["success_rate"] <= 1.0
    assert 0.0 <= s["crash_rate"] <= 1.0
    names = aifm.AifmEnv(aifm.envs.task_of(env_id)).metric_names
    assert set(names) <= set(s["metrics"])
    assert len(rep["per_episode"]["pid"]) == 3
    for f in ("evaluation.json", "evaluation.md", "actions.png", "forces.png"):
        assert (tmp_path / f).is_file(), f
    track = "tracking.png" if env_id == "AIFM/Tethered-v0" else "trajectory.png"
    assert (tmp_path / track).is_file()
    if HAS_RENDER:
        gif = tmp_path / "episode.gif"
        assert gif.is_file() and gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    data = json.loads((tmp_path / "evaluation.json").read_text())
    assert data["seeds"] == [TEST_SEED, TEST_SEED + 2]
    md = (tmp_path / "evaluation.md").read_text()
    assert "| success rate [%] |" in md and "| pid |" in md


def test_signed_errors_are_also_summarised_as_magnitudes() -> None:
    eps = [
        Episode(i, 1.0, 10, True, False, {"final_heading_error_deg": e, "rmse_altitude_m": 0.1})
        for i, e in enumerate([127.3, 103.0, -146.5, -3.5])
    ]
    m = summarize(eps)["metrics"]
    assert m["final_heading_error_deg"]["mean"] == pytest.approx(20.075)  # signed: cancels
    assert m["abs_final_heading_error_deg"]["mean"] == pytest.approx(95.075)
    assert m["abs_final_heading_error_deg"]["max"] == 146.5
    assert "abs_rmse_altitude_m" not in m  # already a magnitude
    table = markdown_table({"x": summarize(eps)})
    assert "| \\|final_heading_error_deg\\| [°] | 95.1 ± " in table
    assert "| final_heading_error_deg [°]" not in table  # the signed mean is in the JSON only
    assert "| length [steps] | 10 ± 0 |" in table
    st = {"mean": 20.0, "std": 3.55e-15}  # 20 s summed from 1000 steps of 20 ms
    assert markdown_table({"x": {**summarize(eps), "length": st}}).count("| 20 ± 0 |") == 1


def test_pid_heading_settles_after_it_rises() -> None:
    kw = {"max_episode_steps": 300}
    eps = run_episodes(BaselineController("AIFM/Heading-v0", kw), "AIFM/Heading-v0", range(8), kw)
    assert sum(e.metrics["rise_time_s"] < 5.9 for e in eps) >= 4  # most reach the band
    for e in eps:
        assert e.metrics["settling_time_s"] >= e.metrics["rise_time_s"], e.metrics


def test_same_seeds_same_numbers_other_seeds_other_numbers(tmp_path: Path) -> None:
    kw = dict(controller="pid", env_id="AIFM/Cruise-v0", episodes=4, env_kwargs=SHORT,
              plots=False, video=False)  # fmt: skip
    a = evaluate(seed=123, out=tmp_path / "a", **kw)
    b = evaluate(seed=123, out=tmp_path / "b", **kw)
    c = evaluate(seed=124, out=tmp_path / "c", **kw)
    assert a["summary"] == b["summary"] and a["per_episode"] == b["per_episode"]
    assert a["per_episode"]["pid"][1] == c["per_episode"]["pid"][0]  # episode k has seed s + k
    assert a["per_episode"]["pid"][0] != c["per_episode"]["pid"][0]


def test_results_do_not_depend_on_batching() -> None:
    seeds = list(range(50, 55))
    ctl = BaselineController("AIFM/Heading-v0", SHORT)
    one = summarize(run_episodes(ctl, "AIFM/Heading-v0", seeds, SHORT, batch=5))
    calls: list[tuple[int, int]] = []
    two = run_episodes(ctl, "AIFM/Heading-v0", seeds, SHORT, batch=2,
                       progress=lambda done, total: calls.append((done, total)))  # fmt: skip
    assert one == summarize(two)
    assert calls[-1] == (5, 5) and [d for d, _ in calls] == sorted(d for d, _ in calls)


@pytest.mark.parametrize("algo", ["PPO", "SAC"])
def test_policy_actions_do_not_depend_on_the_batch(algo: str) -> None:
    import stable_baselines3 as sb3
    from aifm.evaluation.controllers import PolicyController

    env = aifm.AifmEnv("heading")
    model = getattr(sb3, algo)("MlpPolicy", env, seed=0, device="cpu")
    ctl = PolicyController(model)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(100, 23)).astype(np.float32)
    full = ctl.act(obs)
    perm = rng.permutation(100)
    assert ctl.act(obs[perm]).tobytes() == full[perm].tobytes()
    for size in (1, 7, 33, 64):
        for s in range(0, 100, size):
            assert ctl.act(obs[s : s + size]).tobytes() == full[s : s + size].tobytes(), size
    # the plain batched predict agrees to float32 rounding, but its last bits can depend on
    # the batch (BLAS picks kernels by shape): what the blocks are for
    plain = model.predict(obs, deterministic=True)[0]
    parts = np.concatenate([model.predict(obs[s : s + 7], deterministic=True)[0]
                            for s in range(0, 100, 7)])  # fmt: skip
    assert np.allclose(plain, parts, atol=1e-5)


def test_policy_episodes_do_not_depend_on_batching(run_dir: Path) -> None:
    from aifm.evaluation.controllers import make_controller

    ctl, eid, kw, _ = make_controller(run_dir)
    seeds = list(range(300, 307))
    one = run_episodes(ctl, eid, seeds, kw, batch=7)
    three = run_episodes(ctl, eid, seeds, kw, batch=3)
    assert [e.to_json() for e in one] == [e.to_json() for e in three]


def test_evaluate_run_against_pid_cli(run_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    r = _cli("evaluate", str(run_dir), "--compare", "pid", "--episodes", "3", "--seed", "7",
             "--out", str(out), "--frame-stride", "10")  # fmt: skip
    assert r.returncode == 0, r.stderr
    data = json.loads((out / "evaluation.json").read_text())
    assert list(data["summary"]) == ["ppo", "pid"]
    assert data["env_kwargs"] == SHORT  # the run's env configuration is used
    assert data["controllers"]["ppo"]["model"].endswith("best_model.zip")
    md = (out / "evaluation.md").read_text()
    assert "| quantity | ppo | pid |" in md
    assert (out / "learning_curve.png").is_file()
    # the API gives the same numbers as the CLI on the same seeds
    rep = evaluate(run_dir, episodes=3, seed=7, compare=["pid"], out=tmp_path / "api",
                   plots=False, video=False)  # fmt: skip
    assert rep["summary"] == data["summary"]


def test_final_model_and_run_without_normalisation_files(run_dir: Path, tmp_path: Path) -> None:
    rep = evaluate(run_dir, model="final", episodes=2, out=tmp_path, plots=False, video=False)
    assert rep["controllers"]["ppo"]["model"].endswith("model.zip")
    final_only = tmp_path / "final_only"  # a run trained with --eval-freq 0: says so
    final_only.mkdir()
    for f in ("config.yml", "model.zip", "vecnormalize.pkl"):
        if (run_dir / f).exists():
            (final_only / f).write_bytes((run_dir / f).read_bytes())
    r = _cli("evaluate", str(final_only), "--episodes", "1", "--no-plots", "--no-video",
             "--out", str(tmp_path / "f"))  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "has no best_model.zip (trained without evaluations): evaluating its final" in r.stdout
    broken = tmp_path / "broken"
    broken.mkdir()
    for f in ("config.yml", "model.zip"):
        (broken / f).write_bytes((run_dir / f).read_bytes())
    with pytest.raises(ConfigError, match="vecnormalize.pkl is missing"):
        evaluate(broken, episodes=1, plots=False, video=False, out=tmp_path / "b")


def test_clear_errors(tmp_path: Path) -> None:
    r = _cli("evaluate", str(tmp_path / "missing"))
    assert r.returncode == 2 and "does not exist" in r.stderr
    r = _cli("evaluate", str(tmp_path))
    assert r.returncode == 2 and "config.yml" in r.stderr
    r = _cli("evaluate", "--controller", "pid")
    assert r.returncode == 2 and "--env" in r.stderr
    r = _cli("evaluate")
    assert r.returncode == 2 and "run folder" in r.stderr
    r = _cli("evaluate", "--controller", "lqr", "--env", "AIFM/Heading-v0")
    assert r.returncode == 2
    assert "'lqr' is neither 'pid', an .onnx file nor a run folder" in r.stderr
    r = _cli("evaluate", "--controller", "pid", "--env", "AIFM/Tethered-v0", "--episodes", "1",
             "--no-plots", "--no-video", "--out", "/proc/aifm-cannot-write")  # fmt: skip
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "aifm: error: No such file or directory: /proc/aifm-cannot-write" in r.stderr
    r = _cli("sim", "tethered", "--offsets=50", "--out", str(tmp_path / "sim"))
    assert (
        r.returncode == 2 and "offset 50 mm is out of range: the gearbox travels ±5 mm" in r.stderr
    )
    with pytest.raises(ConfigError, match="episodes"):
        evaluate(controller="pid", env_id="AIFM/Heading-v0", episodes=0)
    with pytest.raises(ConfigError, match="unknown environment"):
        evaluate(controller="pid", env_id="AIFM/Hover-v0", episodes=1)


def test_sim_tethered_figure7(tmp_path: Path) -> None:
    r = _cli("sim", "tethered", "--offsets=-5,0,5", "--cycles", "1", "--settle", "0.3",
             "--out", str(tmp_path))  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "figure7.png").is_file()
    meta = json.loads((tmp_path / "means.json").read_text())
    offs = {o["offset_mm"]: o for o in meta["offsets"]}
    assert set(offs) == {-5.0, 0.0, 5.0}
    # mirror gearbox: c = ±5 mirror each other; the larger-amplitude wing thrusts more
    assert offs[5.0]["thrust_right_n"] == pytest.approx(offs[-5.0]["thrust_left_n"])
    assert offs[5.0]["thrust_right_n"] > offs[5.0]["thrust_left_n"]
    rows = (tmp_path / "samples_c+5mm.csv").read_text().splitlines()
    header = rows[0].split(",")
    assert {"crank_deg", "q4_deg", "lift_right_n", "crank_torque_nm"} <= set(header)
    crank = np.array([float(r.split(",")[0]) for r in rows[1:]])
    assert crank[0] == pytest.approx(90.0) and crank[-1] == pytest.approx(450.0)
    r = _cli("sim", "tethered", "--frequency", "4", "--throttle", "0.5")
    assert r.returncode == 2 and "not allowed with" in r.stderr


@pytest.mark.parametrize(
    ("seeds", "message"),
    [([1.5], r"seeds\[0\] = 1.5 must be an integer"), ([0, -1], r"seeds\[1\] = -1 must be in"),
     ([True], r"seeds\[0\] = True"), ("12", "sequence of integers"), ([], "no episodes")],
)  # fmt: skip
def test_evaluation_seeds_must_be_integers(seeds: object, message: str) -> None:
    """A float seed was truncated (1.5 ran seed 1) and a bool ran seed 1."""
    with pytest.raises(ConfigError, match=message):
        run_episodes(BaselineController("heading"), "AIFM/Heading-v0", seeds)  # type: ignore[arg-type]
    eps = run_episodes(BaselineController("heading"), "AIFM/Heading-v0", np.arange(2), SHORT)
    assert [e.seed for e in eps] == [0, 1] and all(type(e.seed) is int for e in eps)


@pytest.mark.ray
def test_ray_run_episodes_checks_seeds_before_any_actor(monkeypatch: pytest.MonkeyPatch) -> None:
    """aifm.ray.run_episodes started its pool of actors (seconds) before a bad seed list was
    refused; it checks the seeds first, as the controller."""
    pytest.importorskip("ray")
    import aifm.ray.evaluate as ray_eval

    def no_pool(*args: object, **kwargs: object) -> None:
        raise AssertionError("a pool was started")

    monkeypatch.setattr(ray_eval, "DistributedEvaluator", no_pool)
    for seeds, message in [([1.5], r"seeds\[0\] = 1.5 must be an integer"), ([], "no episodes")]:
        with pytest.raises(ConfigError, match=message):
            ray_eval.run_episodes("pid", "AIFM/Heading-v0", seeds, SHORT)  # type: ignore[arg-type]


def test_evaluate_refuses_ray_options_it_would_ignore(tmp_path: Path) -> None:
    """evaluate(ray_actors=...) without ray_address ran locally and evaluate(ray_address=...,
    num_threads=...) stepped each actor on one thread, both silently (as the CLI refuses)."""
    kw: dict[str, Any] = dict(controller="pid", env_id="AIFM/Heading-v0", episodes=1,
                              out=tmp_path, plots=False, video=False)  # fmt: skip
    with pytest.raises(ConfigError, match="ray_actors needs ray_address"):
        evaluate(ray_actors=2, **kw)
    with pytest.raises(ConfigError, match="num_threads sets the threads of a local"):
        evaluate(ray_address="local", num_threads=2, **kw)
    assert not any(tmp_path.iterdir())
