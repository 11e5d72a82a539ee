"""aifm.ray on a local Ray instance (2 CPUs): the vector-env facade over actors equals the
in-process vector env bit for bit whatever the number of actors, dead actors are replaced
without changing a bit, distributed evaluation equals local evaluation, RLlib PPO trains."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ray = pytest.importorskip("ray")

import aifm  # noqa: E402
from aifm import ActionError, ConfigError  # noqa: E402
from aifm.envs.vector import AifmVectorEnv  # noqa: E402
from aifm.evaluation.controllers import BaselineController  # noqa: E402
from aifm.evaluation.episodes import run_episodes  # noqa: E402
from aifm.evaluation.evaluate import evaluate  # noqa: E402
from aifm.ray import ActorLost, DistributedEvaluator, RayVectorEnv  # noqa: E402
from aifm.training.train import train  # noqa: E402
from gymnasium.vector import AutoresetMode  # noqa: E402

SHORT = {"max_episode_steps": 25}
EVAL = {"max_episode_steps": 60}


@pytest.fixture(scope="module", autouse=True)
def local_ray() -> Any:
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def actions(n: int, t: int) -> np.ndarray:
    return np.random.default_rng(500 + t).uniform(-1, 1, (n, 2)).astype(np.float32)


def assert_same_step(r1: tuple[Any, ...], r2: tuple[Any, ...], t: int) -> None:
    for k in range(4):
        assert np.asarray(r1[k]).tobytes() == np.asarray(r2[k]).tobytes(), (t, k)
    i1, i2 = r1[4], r2[4]
    assert set(i1) == set(i2), (t, set(i1) ^ set(i2))
    for key in i1:
        if key == "final_info":
            for sub in i1[key]:
                assert np.asarray(i1[key][sub]).tobytes() == np.asarray(i2[key][sub]).tobytes()
        elif key == "final_obs":
            for i in np.flatnonzero(i1["_final_obs"]):
                assert i1[key][i].tobytes() == i2[key][i].tobytes()
        else:
            assert np.asarray(i1[key]).tobytes() == np.asarray(i2[key]).tobytes(), (t, key)


def kill(pid: int) -> None:
    os.kill(pid, signal.SIGKILL)


def test_actors_of_another_aifm_build_are_refused_or_flagged() -> None:
    from aifm._provenance import core_sha256
    from aifm.ray.cluster import check_builds

    mine = {"host": "n1", "core_version": aifm._core.core_version(), "core_sha256": core_sha256()}
    check_builds([mine, dict(mine)])  # same build: silent
    with pytest.raises(ConfigError, match="runs aifm 0.0.0-other"):
        check_builds([mine, dict(mine, core_version="0.0.0-other")])
    with pytest.warns(RuntimeWarning, match="another build"):
        check_builds([dict(mine, core_sha256="f" * 64)])


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("num_actors", [1, 2])
def test_bit_identical_to_the_local_vector_env(mode: AutoresetMode, num_actors: int) -> None:
    n, steps = 7, 60
    local = AifmVectorEnv("heading", num_envs=n, num_threads=1, autoreset_mode=mode, **SHORT)
    remote = RayVectorEnv("heading", n, num_actors, autoreset_mode=mode, **SHORT)
    try:
        assert remote.num_actors == num_actors and sum(remote.shard_sizes) == n
        assert remote.single_observation_space == local.single_observation_space
        assert remote.reward_terms == local.reward_terms
        assert remote.metric_names == local.metric_names
        o1, _ = local.reset(seed=40)
        o2, _ = remote.reset(seed=40)
        assert o1.tobytes() == o2.tobytes() and o2.flags.writeable
        ends = 0
        for t in range(steps):
            if t == 30:  # a masked reset continuing the envs' own streams, then explicit seeds
                mask = np.arange(n) % 2 == 0
                assert local.reset(options={"reset_mask": mask})[0].tobytes() == (
                    remote.reset(options={"reset_mask": mask})[0].tobytes()
                )
            r1, r2 = local.step(actions(n, t)), remote.step(actions(n, t))
            assert_same_step(r1, r2, t)
            ends += int(np.sum(r1[2] | r1[3]))
        assert ends >= n  # autoresets happened
        assert remote.state(5)["position_m"] == local.state(5)["position_m"]
    finally:
        remote.close()


def test_disabled_autoreset_errors_keep_the_shards_consistent() -> None:
    mode = AutoresetMode.DISABLED
    kw = {"max_episode_steps": 3}
    local = AifmVectorEnv("cruise", num_envs=4, num_threads=1, autoreset_mode=mode, **kw)
    remote = RayVectorEnv("cruise", 4, 2, autoreset_mode=mode, **kw)
    try:
        for e in (local, remote):
            with pytest.raises(aifm.ResetNeeded, match="reset"):
                e.step(actions(4, 0))
        assert local.reset(seed=1)[0].tobytes() == remote.reset(seed=1)[0].tobytes()
        for t in range(3):
            assert_same_step(local.step(actions(4, t)), remote.step(actions(4, t)), t)
        for e in (local, remote):
            with pytest.raises(aifm.ResetNeeded, match="needs a reset"):
                e.step(actions(4, 4))
        mask = np.array([True, True, True, True])
        a = local.reset(seed=[7, None, 8, None], options={"reset_mask": mask})[0]
        b = remote.reset(seed=[7, None, 8, None], options={"reset_mask": mask})[0]
        assert a.tobytes() == b.tobytes()
        kill(remote.actor_pids()[1])  # the replacement replays the errors' aftermath too
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            for t in range(2):
                assert_same_step(local.step(actions(4, t)), remote.step(actions(4, t)), t)
    finally:
        remote.close()


def test_disabled_autoreset_refuses_before_any_shard_moves() -> None:
    mode = AutoresetMode.DISABLED
    configs = [{"max_episode_steps": 2}, {"max_episode_steps": 2},
               {"max_episode_steps": 5}, {"max_episode_steps": 5}]  # fmt: skip
    local = AifmVectorEnv("cruise", 4, 1, autoreset_mode=mode, configs=configs)
    remote = RayVectorEnv("cruise", 4, 2, autoreset_mode=mode, configs=configs)
    try:
        local.reset(seed=2)
        remote.reset(seed=2)
        for t in range(2):  # envs 0 and 1 (shard 0) end, envs 2 and 3 (shard 1) go on
            assert_same_step(local.step(actions(4, t)), remote.step(actions(4, t)), t)
        for e in (local, remote):
            with pytest.raises(aifm.ResetNeeded, match="env 0 needs a reset"):
                e.step(actions(4, 2))  # must not move shard 1 either
        mask = np.array([True, True, False, False])
        assert local.reset(options={"reset_mask": mask})[0].tobytes() == (
            remote.reset(options={"reset_mask": mask})[0].tobytes()
        )
        assert_same_step(local.step(actions(4, 3)), remote.step(actions(4, 3)), 3)
    finally:
        remote.close()


def test_replacement_after_a_seeded_reset_of_a_whole_shard() -> None:
    # with one env per shard, a masked reset with explicit seeds resets whole shards: the
    # history restarts there and must replay into a fresh batch (whose first reset is full)
    local = AifmVectorEnv("heading", 2, 1, **SHORT)
    remote = RayVectorEnv("heading", 2, 2, **SHORT)
    try:
        local.reset(seed=0)
        remote.reset(seed=0)
        mask = np.array([True, False])
        for e in (local, remote):
            e.step(actions(2, 0))
            e.reset(seed=[11, None], options={"reset_mask": mask})
            e.step(actions(2, 1))
        kill(remote.actor_pids()[0])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            for t in range(2, 6):
                assert_same_step(local.step(actions(2, t)), remote.step(actions(2, t)), t)
        assert remote.replaced == 1
    finally:
        remote.close()


def test_a_killed_actor_is_replaced_and_replays_bit_identically() -> None:
    n = 5
    local = AifmVectorEnv("cruise", num_envs=n, num_threads=1, **SHORT)
    remote = RayVectorEnv("cruise", n, 2, **SHORT)
    try:
        local.reset(seed=3)
        remote.reset(seed=3)
        for t in range(70):
            if t in (20, 45):
                kill(remote.actor_pids()[t // 40])  # shard 0 at t=20, shard 1 at t=45
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                assert_same_step(local.step(actions(n, t)), remote.step(actions(n, t)), t)
        assert remote.replaced == 2
        kill(remote.actor_pids()[1])  # a state query also replaces a dead actor
        with pytest.warns(RuntimeWarning, match="replayed"):
            assert remote.state(4) == local.state(4)
        assert remote.replaced == 3
    finally:
        remote.close()


def test_history_beyond_replay_limit_makes_a_death_fatal() -> None:
    remote = RayVectorEnv("heading", 2, 2, replay_limit=10, **SHORT)
    try:
        remote.reset(seed=0)
        with pytest.warns(RuntimeWarning, match="replay_limit"):
            for t in range(12):  # 12 env steps per shard > 10: the history is dropped
                remote.step(actions(2, t))
        kill(remote.actor_pids()[0])
        with pytest.raises(ActorLost, match="replay_limit"):
            remote.step(actions(2, 99))
    finally:
        remote.close()


def test_bad_input_raises_and_changes_nothing() -> None:
    local = AifmVectorEnv("heading", num_envs=3, num_threads=1, **SHORT)
    remote = RayVectorEnv("heading", 3, 2, **SHORT)
    try:
        local.reset(seed=9)
        remote.reset(seed=9)
        for bad in (np.zeros((2, 2)), np.full((3, 2), np.nan), np.zeros((3, 2), dtype=object)):
            with pytest.raises(ActionError):
                remote.step(bad)
        with pytest.raises(ConfigError, match="seed"):
            remote.reset(seed=-1)
        with pytest.raises(ConfigError, match="env index"):
            remote.state(3)
        assert_same_step(local.step(actions(3, 0)), remote.step(actions(3, 0)), 0)
    finally:
        remote.close()
    with pytest.raises(ConfigError, match="num_actors"):
        RayVectorEnv("heading", 2, 3)
    with pytest.raises(ConfigError, match="do not fit the cluster's 2 CPUs"):
        RayVectorEnv("heading", 3, 3)  # Ray would wait for a third CPU forever
    with pytest.raises(ConfigError, match="wing.beta_0"):
        RayVectorEnv("heading", 2, 1, params={"wing": {"beta_0": "x"}})
    with pytest.raises(ConfigError, match="unknown environment"):
        RayVectorEnv("AIFM/Nope-v0", 2, 1)
    with pytest.raises(ConfigError, match="beta_0"):  # per-env configs: checked here too
        RayVectorEnv("heading", 2, 1, configs=[{}, {"params": {"wing": {"beta_0": "x"}}}])
    with pytest.raises(ConfigError, match="max_restarts"):
        RayVectorEnv("heading", 2, 1, actor_options={"max_restarts": 3})
    closed = RayVectorEnv("heading", 2, 1)
    closed.close()
    with pytest.raises(ConfigError, match="closed"):
        closed._batch.step(np.zeros((2, 2), dtype=np.float32))


def test_sb3_ppo_learns_on_ray_vec_env() -> None:
    from aifm.ray import RayVecEnv
    from aifm.sb3 import AifmVecEnv
    from stable_baselines3 import PPO

    venv = RayVecEnv("AIFM/Heading-v0", n_envs=4, num_actors=2, seed=1, env_kwargs=SHORT)
    ref = AifmVecEnv("AIFM/Heading-v0", n_envs=4, num_threads=1, seed=1, env_kwargs=SHORT)
    try:
        assert venv.reset().tobytes() == ref.reset().tobytes()
        for t in range(30):
            a = actions(4, t)
            o1, r1, d1, i1 = venv.step(a)
            o2, r2, d2, i2 = ref.step(a)
            assert o1.tobytes() == o2.tobytes() and r1.tobytes() == r2.tobytes()
            assert np.array_equal(d1, d2)
            for x, y in zip(i1, i2, strict=True):
                assert x.keys() == y.keys()
                if "terminal_observation" in x:
                    term = "terminal_observation"
                    assert x[term].tobytes() == y[term].tobytes()
        model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
        model.learn(128)
        assert model.num_timesteps >= 128
    finally:
        venv.close()


# ------------------------------------------------------------------------- evaluation
@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny trained PPO run (normalised observations) on AIFM/Heading-v0."""
    out = tmp_path_factory.mktemp("runs") / "ppo"
    train("ppo", "AIFM/Heading-v0", n_envs=2, timesteps=256, seed=0, out=out,
          hyperparams={"n_steps": 64, "batch_size": 64, "n_epochs": 1, "env_kwargs": EVAL},
          eval_freq=0, checkpoint_freq=0, progress_bar=False, verbose=0)  # fmt: skip
    return out


def test_distributed_evaluation_equals_local_bit_for_bit(run_dir: Path, tmp_path: Path) -> None:
    common = dict(episodes=20, compare=["pid"], env_kwargs=EVAL, plots=False, video=False)
    loc = evaluate(run_dir, out=tmp_path / "local", **common)
    dist = evaluate(run_dir, out=tmp_path / "ray", ray_address="local", ray_actors=2, **common)
    assert dist["execution"] == {"backend": "ray", "actors": 2, "replaced_actors": 0}
    assert loc["per_episode"] == dist["per_episode"]  # every float of every episode
    assert loc["summary"] == dist["summary"]
    on_disk = json.loads((tmp_path / "ray" / "evaluation.json").read_text())
    assert on_disk["per_episode"] == json.loads(json.dumps(loc["per_episode"]))


def test_dead_evaluation_actor_is_replaced_with_the_same_numbers(run_dir: Path) -> None:
    seeds = list(range(7000, 7020))
    ctl = BaselineController("AIFM/Heading-v0", EVAL)
    local = run_episodes(ctl, "AIFM/Heading-v0", seeds, EVAL, record=[11])
    killed: list[int] = []
    with DistributedEvaluator(2) as pool:
        pids = pool.actor_pids()  # asked before the run: the actors are busy during it

        def progress(done: int, total: int) -> None:
            if not killed:  # the first chunk came back: kill the other actor mid-chunk
                killed.append(pids[1])
                kill(pids[1])

        dist = pool.run("pid", "AIFM/Heading-v0", seeds, EVAL, chunk=3, record=[11],
                        progress=progress)  # fmt: skip
        assert pool.replaced >= 1
        policy_local = pool.run(run_dir, "AIFM/Heading-v0", seeds[:6], EVAL, chunk=2)
    assert [e.to_json() for e in dist] == [e.to_json() for e in local]
    assert dist[11].actions is not None and local[11].actions is not None
    assert dist[11].actions.tobytes() == local[11].actions.tobytes()
    assert len(policy_local) == 6 and [e.seed for e in policy_local] == seeds[:6]


def test_a_hung_evaluation_chunk_is_rerun_then_reported() -> None:
    seeds = list(range(7100, 7104))
    with pytest.raises(ConfigError, match="chunk_timeout"):
        DistributedEvaluator(1, chunk_timeout=0)
    # generous limit: the timeout path is armed and changes nothing
    with DistributedEvaluator(1, chunk_timeout=600.0) as pool:
        armed = pool.run("pid", "AIFM/Heading-v0", seeds, EVAL, chunk=2)
        assert pool.replaced == 0
    local = run_episodes(BaselineController("AIFM/Heading-v0", EVAL), "AIFM/Heading-v0", seeds,
                         EVAL)  # fmt: skip
    assert [e.to_json() for e in armed] == [e.to_json() for e in local]
    # a limit no chunk can meet: each overrun kills and replaces the actor, then gives up
    with DistributedEvaluator(1, chunk_timeout=1e-3, max_replacements=1) as pool:
        with pytest.raises(ActorLost, match="hung: chunk 0 ran past"):
            pool.run("pid", "AIFM/Heading-v0", seeds, EVAL, chunk=2)
        assert pool.replaced == 1


def test_evaluate_cli_with_ray(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "aifm", "evaluate", "--controller", "pid", "--env",
         "AIFM/Cruise-v0", "--episodes", "4", "--no-plots", "--no-video", "--out",
         str(tmp_path), "--ray", "--ray-actors", "2"],
        capture_output=True, text=True, timeout=300, check=False,
        env=dict(os.environ, RAY_ADDRESS=""),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    rep = json.loads((tmp_path / "evaluation.json").read_text())
    assert rep["execution"]["backend"] == "ray" and rep["episodes"] == 4
    loc = evaluate(controller="pid", env_id="AIFM/Cruise-v0", episodes=4, plots=False,
                   video=False, out=tmp_path / "local")  # fmt: skip
    assert rep["per_episode"] == json.loads(json.dumps(loc["per_episode"]))


def test_ray_transport_trains_the_same_model_as_inproc(tmp_path: Path) -> None:
    from test_train import same_model, tiny_run

    assert same_model(tiny_run(tmp_path / "inproc", "inproc"), tiny_run(tmp_path / "ray", "ray"))


# ------------------------------------------------------------------------------ RLlib
def tiny_rllib_entry(envs: int, batch: int) -> dict[str, Any]:
    """The shipped Heading entry, shrunk to one env runner and one small epoch."""
    from aifm.training.rllib import read_entry

    entry = read_entry("AIFM/Heading-v0")
    entry["env_runners"] = {"num_env_runners": 1, "num_envs_per_env_runner": envs,
                            "rollout_fragment_length": 64}  # fmt: skip
    entry["training"] = dict(entry["training"], train_batch_size_per_learner=batch,
                             minibatch_size=batch // 2, num_epochs=1)  # fmt: skip
    return entry


def test_rllib_ppo_trains_one_iteration_on_heading(tmp_path: Path) -> None:
    from aifm.evaluation.rllib import RLModuleController
    from aifm.training.rllib import build_config

    cfg = build_config("AIFM/Heading-v0", tiny_rllib_entry(envs=4, batch=256), seed=0)
    algo = cfg.build_algo()
    try:
        kinds = algo.env_runner_group.foreach_env_runner(
            lambda r: type(r.env.unwrapped).__name__, local_env_runner=False
        )
        assert kinds == ["AifmVectorEnv"]  # RLlib steps the native Rust batch
        result = algo.train()
        assert result["num_env_steps_sampled_lifetime"] >= 256
        # no episode has ended (1000 steps each): no return mean yet, so docs/scaling.md's
        # snippet reads it with .get (indexing it was a KeyError)
        assert result["env_runners"].get("episode_return_mean") is None
        ctl = RLModuleController(algo.get_module())
        eps = run_episodes(ctl, "AIFM/Heading-v0", [1, 2], {"max_episode_steps": 10})
        assert [e.length for e in eps] == [10, 10]
        path = algo.save_to_path(str(tmp_path / "ckpt"))
        assert Path(path).is_dir()
    finally:
        algo.stop()


def test_aifm_rllib_run_folder_is_evaluated_locally_and_on_ray_alike(tmp_path: Path) -> None:
    import yaml
    from aifm.training.rllib import train as rllib_train

    entry = tiny_rllib_entry(envs=2, batch=128)
    entry["env_config"] = EVAL
    cfg = tmp_path / "rllib_tiny.yml"
    cfg.write_text(yaml.safe_dump({"AIFM/Heading-v0": entry}))
    run = tmp_path / "run"
    ray_results = Path.home() / "ray_results"
    before = set(ray_results.iterdir()) if ray_results.is_dir() else set()
    res = rllib_train("AIFM/Heading-v0", cfg, run, iterations=1, eval_episodes=2, progress=False)
    assert res["iterations"] == 1 and res["timesteps"] >= 128
    after = set(ray_results.iterdir()) if ray_results.is_dir() else set()
    assert after <= before  # nothing left outside the run folder
    for f in ("config.yml", "progress.csv", "obs_stats.npz", "evaluation.json", "summary.json"):
        assert (run / f).is_file(), f
    assert set(res["evaluation"]) == {"rllib_ppo", "pid"}
    common = dict(episodes=3, compare=["pid"], plots=False, video=False)
    loc = evaluate(run, out=tmp_path / "local", **common)
    dist = evaluate(run, out=tmp_path / "ray", ray_address="local", ray_actors=2, **common)
    assert loc["env_kwargs"] == EVAL  # the run's env_config
    assert list(loc["summary"]) == ["rllib_ppo", "pid"]
    assert loc["per_episode"] == dist["per_episode"]


def test_rllib_config_errors_name_the_key(tmp_path: Path) -> None:
    from aifm.training.hyperparams import config_dir
    from aifm.training.rllib import build_config, lint_file, read_entry

    shipped = config_dir() / "rllib_ppo.yml"
    assert "AIFM/Heading-v0" in lint_file(shipped)
    entry = read_entry("AIFM/Heading-v0")
    with pytest.raises(ConfigError, match="training"):
        build_config("AIFM/Heading-v0", dict(entry, training={"no_such_knob": 1}))
    with pytest.raises(ConfigError, match="normalize must be true or false"):
        build_config("AIFM/Heading-v0", dict(entry, normalize="yes"))
    with pytest.raises(ConfigError, match="unknown key 'trainig'"):
        build_config("AIFM/Heading-v0", dict(entry, trainig={}))
    with pytest.raises(ConfigError, match="gym_env_vectorize_mode"):
        build_config("AIFM/Heading-v0", dict(entry, env_runners={"gym_env_vectorize_mode": "sync"}))
    with pytest.raises(ConfigError, match="wing"):
        build_config("AIFM/Heading-v0", entry, env_config={"params": {"wing": {"nope": 1}}})
    bad = tmp_path / "rllib_bad.yml"
    bad.write_text("AIFM/Nope-v0: {}\n")
    with pytest.raises(ConfigError, match="AIFM/Nope-v0"):
        lint_file(bad)
