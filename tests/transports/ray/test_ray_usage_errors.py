"""aifm.ray as a user meets it (a review of the Ray integration): bad arguments are one clear
aifm error before any actor starts, closed pools and envs say so, a wrong address fails fast
(and leaves no run folder), an interrupted call never leads to a replay with other numbers,
pickling is refused clearly, and an evaluation of a controller on another env than its own is
refused."""

from __future__ import annotations

import os
import pickle
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from aifm import ConfigError  # noqa: E402
from aifm.envs.vector import AifmVectorEnv  # noqa: E402
from aifm.ray import ActorLost, DistributedEvaluator, RayVectorEnv  # noqa: E402
from aifm.ray.actors import BatchWorker  # noqa: E402
from aifm.ray.evaluate import ControllerRecipe  # noqa: E402
from test_ray import SHORT, actions, local_ray  # noqa: E402, F401 - the module's Ray fixture


def free_cpus() -> float:
    """The cluster's free CPUs once the actors killed so far have released theirs."""
    for _ in range(100):
        free = float(ray.available_resources().get("CPU", 0.0))
        if free >= 2.0:
            break
        time.sleep(0.1)
    return free


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"num_actors": True}, "num_actors"),
        ({"num_threads": True}, "num_threads"),
        ({"num_threads": 5000}, "num_threads"),  # was an ActorDiedError with a Ray traceback
        ({"num_cpus": "1"}, "num_cpus"),  # was a TypeError from a comparison
        ({"replay_limit": "x"}, "replay_limit"),
        ({"max_replacements": None}, "max_replacements"),
        ({"max_replacements": -1}, "max_replacements"),
        ({"start_timeout": -1.0}, "start_timeout"),  # Ray aborts the process on this one
        ({"start_timeout": 0}, "start_timeout"),
        ({"actor_options": [("resources", {})]}, "actor_options"),
        ({"actor_options": {"no_such_option": 1}}, "no_such_option"),
        ({"configs": {"max_episode_steps": 5}}, "configs must be a list"),
    ],
)
def test_bad_vector_env_arguments_are_config_errors_before_any_actor(
    kwargs: dict[str, Any], match: str
) -> None:
    with pytest.raises(ConfigError, match=match):
        RayVectorEnv("heading", 2, **{"num_actors": 1, **kwargs})
    assert free_cpus() == 2.0  # no actor was left behind


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"num_actors": True}, "num_actors"),
        ({"num_cpus": "1"}, "num_cpus"),
        ({"torch_threads": "x"}, "torch_threads"),
        ({"max_replacements": -1}, "max_replacements"),
        ({"start_timeout": -5.0}, "start_timeout"),  # Ray aborted the process on this one
        ({"chunk_timeout": True}, "chunk_timeout"),
    ],
)
def test_bad_evaluator_arguments_are_config_errors_before_any_actor(
    kwargs: dict[str, Any], match: str
) -> None:
    with pytest.raises(ConfigError, match=match):
        DistributedEvaluator(**{"num_actors": 1, **kwargs})
    assert free_cpus() == 2.0


def test_numpy_integers_are_accepted_and_threads_capped_like_the_local_env() -> None:
    remote = RayVectorEnv("heading", np.int64(3), np.int64(2), num_threads=4)
    try:
        assert remote.num_actors == 2 and remote.shard_sizes == [
            1,
            2,
        ]  # the larger shards last, as shm
        # as AifmVectorEnv caps its threads at its envs, an actor caps them at its shard's;
        # num_threads is the first actor's, whose shard (1 env, the larger shards last) caps it
        assert remote.num_threads == 1
    finally:
        remote.close()
    with DistributedEvaluator(np.int64(1)) as pool:
        assert pool.num_actors == 1


def test_an_actor_that_cannot_start_is_one_clear_error() -> None:
    from aifm.ray.cluster import ActorPool

    # an error of the batch's constructor inside the actor comes back as aifm's error
    pool = ActorPool(BatchWorker, 1.0, None, 0, 60.0, None)
    with pytest.raises(ConfigError, match="invalid JSON"):
        pool.start([("heading", 2, "{not json", None, 1, "next_step", None)])
    assert pool.actors == []

    class DiesAtOnce:  # a local class: Ray ships it by value
        def __init__(self) -> None:
            os._exit(3)

        def info(self) -> dict[str, Any]:  # pragma: no cover - never reached
            return {}

    # a death while starting (e.g. a node without aifm) is ActorLost, not a raw RayActorError
    pool = ActorPool(DiesAtOnce, 1.0, None, 0, 60.0, None)
    with pytest.raises(ActorLost, match="died while starting"):
        pool.start([()])
    assert free_cpus() == 2.0


def closed_port() -> int:
    """A local TCP port where nothing listens."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def run_python(*args: str, ray_address: str = "") -> subprocess.CompletedProcess[str]:
    """A fresh process (not connected to this module's Ray); the timeout guards a hang."""
    env = dict(os.environ, RAY_ADDRESS=ray_address)
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=120,
                          check=False, env=env)  # fmt: skip


@pytest.mark.parametrize("how", ["argument", "ray_client", "RAY_ADDRESS"])
def test_a_wrong_address_fails_fast_instead_of_retrying_for_minutes(how: str) -> None:
    address = f"127.0.0.1:{closed_port()}"
    if how == "RAY_ADDRESS":
        r = run_python("-c", "from aifm.ray import init\ninit()\n", ray_address=address)
    else:
        address = address if how == "argument" else f"ray://{address}"
        r = run_python("-c", f"from aifm.ray import init\ninit({address!r})\n")
    assert r.returncode != 0
    assert "ConfigError: cannot connect to Ray at" in r.stderr
    assert "nothing answers there" in r.stderr


def test_aifm_rllib_that_cannot_start_leaves_no_run_folder(tmp_path: Path) -> None:
    out = tmp_path / "run"
    address = f"127.0.0.1:{closed_port()}"
    r = run_python("-m", "aifm", "rllib", "--ray", address, "--out", str(out),
                   "--iterations", "1", "--eval-episodes", "0", "--no-progress")  # fmt: skip
    assert r.returncode != 0 and "nothing answers there" in r.stderr
    assert not out.exists()  # was a folder with config.yml: a retry needed --force


def test_closed_envs_and_pools_say_so() -> None:
    from aifm.ray import RayVecEnv

    venv = RayVectorEnv("heading", 2, 1)
    venv.close()
    with pytest.raises(ConfigError, match="closed"):
        venv.actor_pids()  # was [] without a word
    with pytest.raises(ConfigError, match="closed"):
        venv.state(0)
    sb3 = RayVecEnv("AIFM/Heading-v0", n_envs=2, num_actors=1, seed=0)
    assert sb3.num_actors == 1 and sb3.shard_sizes == [2] and sb3.replaced == 0
    sb3.close()
    sb3.close()
    for call in (sb3.reset, lambda: sb3.step(np.zeros((2, 2), dtype=np.float32))):
        with pytest.raises(ConfigError, match="this RayVecEnv is closed"):
            call()
    pool = DistributedEvaluator(1)
    pool.close()
    with pytest.raises(ConfigError, match="DistributedEvaluator is closed"):
        pool.run("pid", "AIFM/Heading-v0", [1], SHORT)  # was a ZeroDivisionError
    with pytest.raises(ConfigError, match="closed"):
        pool.actor_pids()


def test_ray_vec_env_checks_its_arguments_as_the_local_vec_env() -> None:
    from aifm.ray import RayVecEnv

    with pytest.raises(ConfigError, match="n_envs"):
        RayVecEnv("AIFM/Heading-v0", n_envs=0, num_actors=1)
    with pytest.raises(ConfigError, match="seed"):
        RayVecEnv("AIFM/Heading-v0", n_envs=2, num_actors=1, seed=-1)
    assert free_cpus() == 2.0


def test_pickling_is_refused_with_a_clear_type_error() -> None:
    from aifm.ray import RayVecEnv

    for env in (RayVectorEnv("heading", 1, 1), RayVecEnv("AIFM/Heading-v0", 1, 1)):
        try:
            with pytest.raises(TypeError, match=f"cannot pickle a {type(env).__name__}"):
                pickle.dumps(env)
        finally:
            env.close()


def test_an_interrupted_step_never_leads_to_a_replay_with_other_numbers(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import aifm.ray.vector as rv

    local = AifmVectorEnv("heading", 2, 1, **SHORT)
    remote = RayVectorEnv("heading", 2, 2, **SHORT)
    try:
        local.reset(seed=5)
        remote.reset(seed=5)
        real_get, calls = rv.get, []

        def get_interrupted_on_shard_1(ref: Any, timeout: float | None = None) -> Any:
            calls.append(ref)
            if len(calls) == 2:  # shard 0 answered; Ctrl-C while waiting for shard 1
                real_get(ref)  # (the actor did step: a Ctrl-C does not stop it)
                raise KeyboardInterrupt
            return real_get(ref, timeout)

        monkeypatch.setattr(rv, "get", get_interrupted_on_shard_1)
        with pytest.raises(KeyboardInterrupt):
            remote.step(actions(2, 0))
        monkeypatch.setattr(rv, "get", real_get)
        os.kill(remote.actor_pids()[1], 9)
        # the driver cannot know what shard 1 did: replaying would give other numbers
        with pytest.raises(ActorLost, match="interrupted"):
            remote.step(actions(2, 1))
    finally:
        remote.close()
    # a reset with explicit seeds makes the past irrelevant: replacement works again
    remote = RayVectorEnv("heading", 2, 2, **SHORT)
    try:
        for e in (local, remote):
            e.reset(seed=6)
        remote._batch.shards[1].drop("a call to it was interrupted")
        remote.reset(seed=6)
        os.kill(remote.actor_pids()[1], 9)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            for t in range(3):
                assert remote.step(actions(2, t))[0].tobytes() == (
                    local.step(actions(2, t))[0].tobytes()
                )
        assert remote.replaced == 1
    finally:
        remote.close()


def test_evaluating_a_controller_on_another_env_is_refused(tmp_path: Path) -> None:
    import aifm.ray
    from aifm.evaluation.controllers import BaselineController

    run = tmp_path / "run"  # what pack_controller reads of a run folder
    run.mkdir()
    (run / "config.yml").write_text("algo: ppo\nenv_id: AIFM/Heading-v0\n")
    (run / "model.zip").write_bytes(b"not read here")
    with pytest.raises(ConfigError, match="trained on AIFM/Heading-v0, not AIFM/Cruise-v0"):
        aifm.ray.run_episodes(run, "AIFM/Cruise-v0", [1], SHORT, num_actors=1)
    # a controller object of aifm.evaluate (what the local run_episodes takes): was "run
    # folder <aifm.evaluation.controllers.BaselineController object at 0x...> does not exist"
    with pytest.raises(ConfigError, match="controller must be 'pid', a run folder"):
        aifm.ray.run_episodes(BaselineController("AIFM/Heading-v0", SHORT), "AIFM/Heading-v0",
                              [1], SHORT, num_actors=1)  # fmt: skip
    heading_pid = ControllerRecipe("pid", "pid", "AIFM/Heading-v0", dict(SHORT), key="h")
    with DistributedEvaluator(1) as pool:
        # was a numpy broadcasting ValueError from inside an actor
        with pytest.raises(ConfigError, match="is for AIFM/Heading-v0, not AIFM/Cruise-v0"):
            pool.run(heading_pid, "AIFM/Cruise-v0", [1], SHORT)
        eps = pool.run(heading_pid, "heading", [1], SHORT)  # a task name is the same env
        assert [e.length for e in eps] == [25]
        with pytest.raises(ConfigError, match="chunk = True must be an integer"):
            pool.run(heading_pid, "heading", [1], SHORT, chunk=True)  # was a chunk of 1
        assert pool.run(heading_pid, "heading", [1], SHORT, chunk=np.int64(1)) == eps


def test_after_ray_shutdown_envs_and_pools_say_so_and_start_no_new_ray() -> None:
    # last in this module: it shuts Ray down and starts it again for the fixture's teardown
    import aifm.ray

    venv = RayVectorEnv("heading", 2, 1)
    venv.reset(seed=0)
    pool = DistributedEvaluator(1)
    aifm.ray.shutdown()
    try:
        # each was a bare Exception ("Can't find actor ...") after a new local Ray instance
        # had been started in the background by the first call
        for call in (
            lambda: venv.step(np.zeros((2, 2), dtype=np.float32)),
            lambda: venv.reset(seed=0),
            lambda: venv.state(0),
            lambda: pool.run("pid", "AIFM/Heading-v0", [1], SHORT),
        ):
            with pytest.raises(ConfigError, match="Ray was shut down"):
                call()
        pool.close()  # was ray.kill: a new local Ray instance, also from __del__ at exit
        assert not ray.is_initialized()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        with pytest.raises(ConfigError, match="Ray was shut down"):  # another Ray instance
            venv.step(np.zeros((2, 2), dtype=np.float32))
    finally:
        venv.close()
        pool.close()
        if not ray.is_initialized():
            ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)


def test_rllib_takes_task_names_as_everywhere_in_aifm() -> None:
    from aifm.training.rllib import build_config, read_entry

    # `aifm rllib --env heading` said: unknown environment 'heading': expected one of
    # [..., 'default'] (aifm train, evaluate and the envs take task names)
    assert read_entry("heading") == read_entry("AIFM/Heading-v0")
    assert build_config("heading", read_entry("heading")).env == "aifm:AIFM/Heading-v0"
    with pytest.raises(ConfigError, match="unknown environment 'AIFM/Nope-v0'") as err:
        read_entry("AIFM/Nope-v0")
    assert "default" not in str(err.value)  # not an environment


def test_evaluate_cli_refuses_ray_actors_without_ray(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from aifm.cli import main

    # was a local evaluation, the --ray-actors silently ignored
    out = str(tmp_path / "ev")
    argv = ["evaluate", "--controller", "pid", "--env", "AIFM/Heading-v0", "--episodes", "1",
            "--no-plots", "--no-video", "--out", out, "--ray-actors", "2"]  # fmt: skip
    assert main(argv) == 2
    assert "--ray-actors needs --ray" in capsys.readouterr().err
    assert not (tmp_path / "ev").exists()


def test_evaluate_cli_refuses_num_threads_with_ray(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from aifm.cli import main

    # the actors stepped on one thread each, the --num-threads silently ignored
    out = str(tmp_path / "ev")
    argv = ["evaluate", "--controller", "pid", "--env", "AIFM/Heading-v0", "--episodes", "1",
            "--no-plots", "--no-video", "--out", out, "--ray", "--num-threads", "4"]  # fmt: skip
    assert main(argv) == 2
    assert "--num-threads sets the threads of a local evaluation" in capsys.readouterr().err
    assert not (tmp_path / "ev").exists()


def test_a_hung_vector_env_actor_is_replaced_then_reported() -> None:
    """A vector env's step waited for ever on an actor that was alive but stuck (only the
    evaluator had a timeout). ``call_timeout`` treats an overrun as a death."""
    with pytest.raises(ConfigError, match="call_timeout"):
        RayVectorEnv("heading", 2, 1, call_timeout=0)
    local = AifmVectorEnv("heading", num_envs=3, num_threads=1, **SHORT)
    # generous limit: armed, changes nothing
    remote = RayVectorEnv("heading", 3, 2, call_timeout=600.0, **SHORT)
    try:
        same = [remote.reset(seed=9)[0].tobytes() == local.reset(seed=9)[0].tobytes()]
        for t in range(30):  # across an autoreset
            a = actions(3, t)
            r, lo = remote.step(a), local.step(a)
            same.append(all(np.asarray(r[k]).tobytes() == np.asarray(lo[k]).tobytes()
                            for k in range(4)))  # fmt: skip
        assert all(same) and remote.replaced == 0
    finally:
        remote.close()
    # a limit no call can meet: each overrun kills and replaces the actor, then gives up
    remote = RayVectorEnv("heading", 2, 1, call_timeout=1e-4, max_replacements=1, **SHORT)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # the replacement's warning
            with pytest.raises(ActorLost, match="hung: shard 0 did not answer within"):
                remote.reset(seed=1)
        assert remote.replaced == 1
    finally:
        remote.close()
