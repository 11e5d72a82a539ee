"""``aifm.sb3.AifmVecEnv`` implements SB3's VecEnv: training, wrappers, evaluation."""

from __future__ import annotations

import aifm
import numpy as np
from aifm.sb3 import AifmVecEnv
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize


def test_terminal_observation_and_time_limit_flag() -> None:
    venv = AifmVecEnv("AIFM/Cruise-v0", n_envs=2, seed=3, env_kwargs={"max_episode_steps": 4})
    obs = venv.reset()
    single = aifm.AifmEnv("cruise", max_episode_steps=4)
    so, _ = single.reset(seed=4)
    assert obs[1].tobytes() == so.tobytes()
    for _ in range(4):
        a = np.full((2, 2), 0.1, dtype=np.float32)
        obs, rew, done, infos = venv.step(a)
        so, *_ = single.step(a[1])
    assert done.all() and rew.dtype == np.float32
    assert infos[1]["terminal_observation"].tobytes() == so.tobytes()
    assert infos[1]["TimeLimit.truncated"] is True
    assert "is_success" in infos[1]
    assert venv.get_attr("task") == ["cruise", "cruise"]
    assert venv.env_is_wrapped(VecMonitor) == [False, False]
    assert len(venv.env_method("state")) == 2
    assert venv.seed(7) == [7, 8]


def test_ppo_and_sac_train_under_vecmonitor_and_vecnormalize(tmp_path) -> None:
    venv = VecNormalize(VecMonitor(AifmVecEnv("AIFM/Heading-v0", n_envs=4, seed=0)))
    ppo = PPO("MlpPolicy", venv, n_steps=128, batch_size=128, n_epochs=1, seed=0, device="cpu")
    ppo.learn(total_timesteps=1024)
    venv.save(tmp_path / "vecnormalize.pkl")
    loaded = VecNormalize.load(
        tmp_path / "vecnormalize.pkl", VecMonitor(AifmVecEnv("AIFM/Heading-v0", n_envs=4))
    )
    assert np.allclose(loaded.obs_rms.mean, venv.obs_rms.mean)
    assert np.allclose(loaded.obs_rms.var, venv.obs_rms.var)
    assert loaded.ret_rms.count == venv.ret_rms.count
    monitor = tmp_path / "monitor.csv"
    sac_env = VecMonitor(AifmVecEnv("AIFM/Tethered-v0", n_envs=2, seed=1), str(monitor))
    assert '"env_id": "AIFM/Tethered-v0"' in monitor.read_text().splitlines()[0]
    assert [s.id for s in sac_env.get_attr("spec")] == ["AIFM/Tethered-v0"] * 2
    sac = SAC("MlpPolicy", sac_env, learning_starts=200, batch_size=64, seed=0, device="cpu")
    sac.learn(total_timesteps=600)
    assert sac.num_timesteps >= 600


def test_eval_callback_and_evaluate_policy_report_success(tmp_path) -> None:
    cfg = {"max_episode_steps": 20}
    train = VecMonitor(AifmVecEnv("AIFM/Heading-v0", n_envs=2, seed=0, env_kwargs=cfg))
    evalenv = VecMonitor(AifmVecEnv("AIFM/Heading-v0", n_envs=2, seed=100, env_kwargs=cfg))
    cb = EvalCallback(evalenv, n_eval_episodes=2, eval_freq=64, log_path=str(tmp_path), verbose=0)
    model = PPO("MlpPolicy", train, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256, callback=cb)
    data = np.load(tmp_path / "evaluations.npz")
    assert data["results"].shape[0] >= 1
    assert "successes" in data.files
    mean, _std = evaluate_policy(model, evalenv, n_eval_episodes=4)
    assert np.isfinite(mean) and mean > 0
