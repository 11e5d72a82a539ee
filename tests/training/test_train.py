"""``aifm train`` end to end on tiny runs: the Python API and the CLI (subprocess), the run
folder's files, determinism, Ctrl-C, and clear errors."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from aifm import ConfigError
from aifm.training.train import train

# short episodes and small rollouts keep every run to a few seconds
TINY = {"n_steps": 64, "batch_size": 128, "n_epochs": 2, "env_kwargs": {"max_episode_steps": 64}}
TINY_CLI = [
    "--hyperparams",
    "n_steps=64",
    "batch_size=128",
    "n_epochs=2",
    "env_kwargs.max_episode_steps=64",
]


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run(
        [sys.executable, "-m", "aifm", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        check=False,
    )


def test_train_api_writes_the_run_folder(tmp_path: Path) -> None:
    out = tmp_path / "run"
    res = train(
        "ppo",
        "AIFM/Heading-v0",
        n_envs=4,
        timesteps=1024,
        seed=3,
        out=out,
        hyperparams=TINY,
        eval_freq=512,
        eval_episodes=3,
        checkpoint_freq=512,
        progress_bar=False,
        verbose=0,
    )
    assert res.status == "completed" and res.timesteps >= 1024
    assert 0.0 < res.env_fraction < 1.0 and res.env_step_s > 0 and res.steps_per_s > 0
    assert len(res.evaluations) >= 2 and res.best_success_rate is not None
    assert res.baseline_success_rate is not None
    for name in (
        "config.yml",
        "args.yml",
        "command.txt",
        "versions.yml",
        "env_config.json",
        "model.zip",
        "vecnormalize.pkl",
        "best_model.zip",
        "best_vecnormalize.pkl",
        "evaluations.csv",
        "baseline_eval.json",
        "progress.csv",
        "monitor.csv",
        "result.yml",
    ):
        assert (out / name).is_file(), name
    assert list((out / "checkpoints").glob("model_*_steps.zip"))
    assert list((out / "checkpoints").glob("model_vecnormalize_*_steps.pkl"))
    assert list((out / "tb").rglob("events.out.tfevents.*"))
    cfg = yaml.safe_load((out / "config.yml").read_text())
    assert cfg["algo"] == "ppo" and cfg["env_id"] == "AIFM/Heading-v0" and cfg["seed"] == 3
    assert cfg["hyperparams"]["n_steps"] == 64 and cfg["hyperparams"]["n_envs"] == 4
    assert cfg["hyperparams"]["learning_rate"] == "lin_3e-4"  # schedules stay readable
    ver = yaml.safe_load((out / "versions.yml").read_text())
    assert {"aifm", "core", "git_commit", "env_config_sha256", "stable_baselines3"} <= set(ver)
    cmd = (out / "command.txt").read_text()
    assert cmd.startswith("aifm train --algo ppo --env AIFM/Heading-v0")
    result = yaml.safe_load((out / "result.yml").read_text())
    assert result["status"] == "completed" and result["timesteps"] == res.timesteps
    progress = (out / "progress.csv").read_text().splitlines()[0]
    assert "rollout/success_rate" in progress and "eval/success_rate" in progress


def test_same_seed_trains_the_same_policy(tmp_path: Path) -> None:
    rows = []
    for k in range(2):
        res = train(
            "ppo",
            "AIFM/Cruise-v0",
            n_envs=2,
            timesteps=256,
            seed=11,
            out=tmp_path / f"r{k}",
            hyperparams=TINY,
            eval_freq=256,
            eval_episodes=2,
            checkpoint_freq=0,
            progress_bar=False,
            verbose=0,
        )
        rows.append(res.evaluations[-1])
    assert rows[0] == rows[1]


def test_train_cli_sac_and_reproducibility_files(tmp_path: Path) -> None:
    out = tmp_path / "sac"
    r = _cli(
        "train", "--algo", "sac", "--env", "AIFM/Tethered-v0", "--n-envs", "2",
        "--timesteps", "400", "--seed", "1", "--out", str(out), "--eval-freq", "400",
        "--eval-episodes", "2", "--checkpoint-freq", "0", "--no-progress",
        "--hyperparams", "learning_starts=100", "batch_size=32", "buffer_size=2000",
        "env_kwargs.max_episode_steps=50",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "completed" in r.stdout
    assert (out / "model.zip").is_file()
    assert (out / "vecnormalize.pkl").is_file()  # SAC entries normalise observations
    args = yaml.safe_load((out / "args.yml").read_text())
    assert args["algo"] == "sac" and args["timesteps"] == 400
    assert "--timesteps 400" in (out / "command.txt").read_text()


def same_model(a: Path, b: Path) -> bool:
    """Whether two runs saved the same policy parameters, bit for bit."""
    from stable_baselines3 import PPO

    pa = PPO.load(a / "model.zip", device="cpu").policy.state_dict()
    pb = PPO.load(b / "model.zip", device="cpu").policy.state_dict()
    return pa.keys() == pb.keys() and all(pa[k].numpy().tobytes() == pb[k].numpy().tobytes()
                                          for k in pa)  # fmt: skip


def tiny_run(out: Path, transport: str, seed: int = 0) -> Path:
    train("ppo", "AIFM/Heading-v0", n_envs=4, transport=transport, timesteps=256, seed=seed,
          out=out, hyperparams={"n_steps": 64, "batch_size": 128, "n_epochs": 1,
                                "env_kwargs": {"max_episode_steps": 40}},
          eval_freq=0, checkpoint_freq=0, progress_bar=False, verbose=0, num_threads=2)  # fmt: skip
    return out


def test_shm_transport_trains_the_same_model_as_inproc(tmp_path: Path) -> None:
    a = tiny_run(tmp_path / "inproc", "inproc")
    b = tiny_run(tmp_path / "shm", "shm")
    c = tiny_run(tmp_path / "other_seed", "inproc", seed=1)
    assert same_model(a, b)
    assert not same_model(a, c)  # the comparison can fail
    assert yaml.safe_load((b / "args.yml").read_text())["transport"] == "shm"
    with pytest.raises(ConfigError, match="transport"):
        train(transport="carrier-pigeon", out=tmp_path / "y")


def test_bad_config_and_occupied_out_are_clear_errors(tmp_path: Path) -> None:
    bad = tmp_path / "ppo.yml"
    bad.write_text("default:\n  n_step: 64\n")
    r = _cli("train", "--config", str(bad), "--out", str(tmp_path / "a"))
    assert r.returncode == 2 and "n_step" in r.stderr and "n_steps" in r.stderr
    r = _cli("train", "--config", str(tmp_path / "nope.yml"), "--out", str(tmp_path / "b"))
    assert r.returncode == 2 and "does not exist" in r.stderr
    r = _cli("train", "--hyperparams", "gamma", "--out", str(tmp_path / "c"))
    assert r.returncode == 2 and "KEY=VALUE" in r.stderr
    occupied = tmp_path / "occupied"
    occupied.mkdir()
    (occupied / "notes.txt").write_text("mine")
    r = _cli("train", "--out", str(occupied), "--timesteps", "64")
    assert r.returncode == 2 and "--force" in r.stderr
    r = _cli("train", "--out", str(occupied), "--timesteps", "64", "--force")
    assert r.returncode == 2 and "does not look like a run folder" in r.stderr
    assert (occupied / "notes.txt").exists()


def test_failed_set_up_leaves_no_run_folder_and_eval_freq_0_evaluates_nothing(
    tmp_path: Path,
) -> None:
    out, empty = tmp_path / "x1", tmp_path / "empty"
    empty.mkdir()
    for where in (out, empty):
        with pytest.raises(ConfigError, match="n_steps"):
            train("ppo", "AIFM/Heading-v0", timesteps=64, out=where, progress_bar=False,
                  verbose=0, hyperparams={"n_steps": "abc"})  # fmt: skip
    assert not out.exists()  # made by the failed call: removed
    assert empty.is_dir() and not any(empty.iterdir())  # the user's folder: emptied, kept
    run = tiny_run(out, "inproc")  # the retry needs no --force
    names = {p.name for p in run.iterdir()}
    assert {"model.zip", "result.yml"} <= names
    assert not names & {"best_model.zip", "evaluations.csv", "baseline_eval.json"}, names


def test_ctrl_c_saves_what_was_learnt(tmp_path: Path) -> None:
    out = tmp_path / "int"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "aifm", "train", "--n-envs", "2", "--timesteps", "10000000",
         "--out", str(out), "--eval-freq", "0", "--checkpoint-freq", "0", "--no-progress",
         *TINY_CLI],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        # a shell's background job ignores SIGINT, and Python keeps an ignored SIGINT ignored
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        progress = out / "progress.csv"
        while time.monotonic() < deadline:
            if progress.exists() and len(progress.read_text().splitlines()) >= 3:
                break
            assert proc.poll() is None, proc.communicate()[1]
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "interrupted" in stdout
    assert (out / "model.zip").is_file() and (out / "vecnormalize.pkl").is_file()
    result = yaml.safe_load((out / "result.yml").read_text())
    assert result["status"] == "interrupted" and 0 < result["timesteps"] < 10_000_000
