"""``aifm record``: Minari datasets of a controller's episodes, whose env spec makes the aifm
env again and whose observations, actions, rewards, terminations and truncations are bit for
bit those of a replay of the same seeds."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from aifm import Baseline, ConfigError
from aifm.datasets import record

minari = pytest.importorskip("minari")
pytest.importorskip("h5py")

KW = {"max_episode_steps": 150}  # short episodes; the spec must carry the limit


@pytest.fixture(autouse=True)
def _datasets_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    return tmp_path / "datasets"


def _fly_pid(env_id: str, seed: int) -> dict[str, np.ndarray]:
    """An independent episode of the PID on a fresh env: what the dataset must hold."""
    env = gym.make(env_id, **KW)
    ctl = Baseline(env)
    obs, _ = env.reset(seed=seed)
    ctl.reset()
    out: dict[str, list] = {"observations": [obs], "actions": [], "rewards": [],
                            "terminations": [], "truncations": []}  # fmt: skip
    done = False
    while not done:
        a = ctl.act(obs)
        obs, r, te, tr, _ = env.step(a)
        for k, v in zip(out, (obs, a, r, te, tr), strict=False):
            out[k].append(v)
        done = te or tr
    env.close()
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.mark.parametrize("env_id", ["AIFM/Cruise-v0", "AIFM/Tethered-v0"])
def test_pid_dataset_equals_a_replay_of_the_same_seeds_bit_for_bit(env_id: str) -> None:
    ds_id = f"aifm/{env_id.split('/')[1].split('-')[0].lower()}-pid-v0"
    record("pid", ds_id, env_id=env_id, episodes=3, seed=100, env_kwargs=KW)
    ds = minari.load_dataset(ds_id)
    assert ds.total_episodes == 3 and ds.total_steps == 3 * 150
    env = ds.recover_environment()
    assert env.spec.id == env_id and env.spec.max_episode_steps == 150
    assert type(env.unwrapped).__name__ == "AifmEnv"
    meta = ds.storage.get_episode_metadata(range(3))
    for k, (ep, m) in enumerate(zip(ds.iterate_episodes(), meta, strict=True)):
        assert int(m["seed"]) == 100 + k
        want = _fly_pid(env_id, 100 + k)
        assert ep.observations.dtype == np.float32 and ep.actions.dtype == np.float32
        for key in want:
            got = np.asarray(getattr(ep, key))
            assert got.shape == want[key].shape, key
            assert got.tobytes() == want[key].astype(got.dtype).tobytes(), (k, key)
        assert ep.truncations[-1] and not ep.terminations.any()
        # the recovered env replays the recorded actions to the same bits
        obs, _ = env.reset(seed=int(m["seed"]))
        assert obs.tobytes() == ep.observations[0].tobytes()
        for t, a in enumerate(ep.actions):
            obs, r, te, tr, _ = env.step(a)
            assert obs.tobytes() == ep.observations[t + 1].tobytes()
            assert r == ep.rewards[t] and te == ep.terminations[t] and tr == ep.truncations[t]
    env.close()


def test_record_cli_and_clear_errors(
    tmp_path: Path,
    _datasets_path: Path,  # noqa: PT019 - its value is used below
) -> None:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "aifm", "record", "--controller", "pid", "--env",
           "AIFM/Heading-v0", "--episodes", "1", "--out", "aifm/heading-pid-v0"]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300, check=False)
    assert r.returncode == 0, r.stderr
    assert "1 episodes, 1000 steps" in r.stdout
    ds = minari.load_dataset("aifm/heading-pid-v0")
    assert ds.env_spec.id == "AIFM/Heading-v0"
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300, check=False)
    assert r.returncode == 2 and "exists already" in r.stderr and "--force" in r.stderr
    r = subprocess.run([*cmd[:-1], "aifm/robust-v0", "--setting", "robust"], capture_output=True,
                       text=True, env=env, timeout=300, check=False)  # fmt: skip
    assert r.returncode == 0, r.stderr
    robust = minari.load_dataset("aifm/robust-v0")
    assert robust.env_spec.kwargs.get("setting") == "robust"  # the episodes replay as flown
    robust_obs = next(iter(robust.iterate_episodes())).observations
    nominal_obs = next(iter(ds.iterate_episodes())).observations
    assert not np.array_equal(robust_obs, nominal_obs)  # same seed, another world
    with pytest.raises(ConfigError, match="'nominal' does not exist.*default, robust"):
        record("pid", "aifm/x-v0", env_id="AIFM/Heading-v0", episodes=1, setting="nominal")
    with pytest.raises(ConfigError, match="dataset id"):
        record("pid", "no version", env_id="AIFM/Heading-v0", episodes=1)
    with pytest.raises(ConfigError, match="episodes"):
        record("pid", "aifm/x-v0", env_id="AIFM/Heading-v0", episodes=0)
    assert not (_datasets_path / "aifm" / "x-v0").exists()
