"""Shared-memory vector envs (``aifm.shm``): bit-identical parity with the in-process vector
env, SB3 training, faults (killed clients and servers, stale files, version mismatch,
malformed messages, double attach), file permissions and a third-party client written with
the PyPI ``iceoryx2`` package in a separate process.

Every test runs in a private iceoryx2 domain (``AIFM_SHM_ROOT``/``AIFM_SHM_PREFIX``) with
unique run ids; fixtures stop every process they started and remove the domain's files even
when a test fails.
"""

from __future__ import annotations

import importlib.util
import json
import os
import secrets
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import aifm
import numpy as np
import pytest
from aifm import ConfigError, _core, shm
from aifm.envs.vector import AifmVectorEnv
from aifm.shm import (
    Launcher,
    ProtocolMismatch,
    ServerGone,
    ShardBusy,
    ShmError,
    ShmVectorEnv,
    plan_shards,
)
from aifm.shm import vector as shm_vector
from gymnasium.vector import AutoresetMode

HERE = Path(__file__).resolve().parent
THIRD_PARTY = HERE / "test_shm_thirdparty.py"
PY = sys.executable
# the PyPI binding is only looked up here, never imported into this process
needs_pypi_iceoryx2 = pytest.mark.skipif(
    importlib.util.find_spec("iceoryx2") is None,
    reason="the third-party client needs the PyPI package iceoryx2==0.10.*",
)


@pytest.fixture(scope="module", autouse=True)
def domain() -> Iterator[SimpleNamespace]:
    """A private iceoryx2 domain for this module; removed at the end whatever happened."""
    tag = secrets.token_hex(4)
    root = Path(f"/tmp/aifm-shm-test-{os.getpid()}-{tag}")
    prefix = f"aifmt{tag}_"
    old = {k: os.environ.get(k) for k in ("AIFM_SHM_ROOT", "AIFM_SHM_PREFIX")}
    os.environ["AIFM_SHM_ROOT"] = str(root)
    os.environ["AIFM_SHM_PREFIX"] = prefix
    try:
        yield SimpleNamespace(root=root, prefix=prefix)
    finally:
        shm_vector._stop_all()
        try:
            _core.shm_cleanup()
        except Exception:
            pass
        shutil.rmtree(root, ignore_errors=True)
        for f in Path("/dev/shm").glob(prefix + "*"):
            f.unlink(missing_ok=True)
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@pytest.fixture
def procs() -> Iterator[list[subprocess.Popen]]:
    """Processes started by a test: killed at teardown."""
    started: list[subprocess.Popen] = []
    yield started
    for p in started:
        if p.poll() is None:
            p.kill()
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass


@pytest.fixture
def closing() -> Iterator[Callable[[Any], Any]]:
    """Register envs/launchers to close at teardown."""
    objs: list[Any] = []

    def add(x: Any) -> Any:
        objs.append(x)
        return x

    yield add
    for x in reversed(objs):
        try:
            if isinstance(x, Launcher):
                x.stop(timeout=2.0)
            else:
                x.close()
        except Exception:
            pass


def run_id() -> str:
    return "t" + secrets.token_hex(5)


def actions(n: int, t: int) -> np.ndarray:
    return np.random.default_rng(1000 + t).uniform(-1, 1, (n, 2)).astype(np.float32)


def same(a: Any, b: Any, where: str = "") -> None:
    """Bit-identical values (arrays, dicts of arrays, object arrays of rows)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), (where, a.keys(), b.keys())
        for k in a:
            same(a[k], b[k], f"{where}.{k}")
        return
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape, (where, a.dtype, b.dtype, a.shape, b.shape)
    if a.dtype == object:
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            if x is None or y is None:
                assert x is None and y is None, (where, i)
            else:
                same(x, y, f"{where}[{i}]")
        return
    assert a.tobytes() == b.tobytes(), where


def same_step(r1: tuple, r2: tuple, t: int) -> None:
    for k, name in enumerate(["obs", "rewards", "terminated", "truncated"]):
        same(r1[k], r2[k], f"step {t} {name}")
    same(r1[4], r2[4], f"step {t} infos")


# ---------------------------------------------------------------------------------- parity


@pytest.mark.parametrize(
    ("n", "workers", "per_worker", "mode", "task"),
    [
        (1, 1, 1, AutoresetMode.NEXT_STEP, "heading"),
        (1, 2, 1, AutoresetMode.SAME_STEP, "heading"),
        (64, 1, 1, AutoresetMode.SAME_STEP, "cruise"),
        (64, 2, 1, AutoresetMode.NEXT_STEP, "heading"),
        (64, 2, 2, AutoresetMode.SAME_STEP, "heading"),
        (7, 2, 1, AutoresetMode.NEXT_STEP, "tethered"),
        (
            4,
            2,
            1,
            AutoresetMode.NEXT_STEP,
            "AIFM/Heading-v1",
        ),  # the id's version reaches the server
        (3, 2, 1, AutoresetMode.SAME_STEP, "AIFM/Gust-v1"),  # the suite's tasks (issue 19)
        (2, 1, 1, AutoresetMode.NEXT_STEP, "AIFM/Recovery-v1"),
        (2, 1, 1, AutoresetMode.SAME_STEP, "AIFM/Waypoints-v1"),
    ],
)
def test_bit_identical_to_the_in_process_vector_env(
    n: int, workers: int, per_worker: int, mode: AutoresetMode, task: str, closing
) -> None:
    cfg = {"max_episode_steps": 13}
    env = closing(
        ShmVectorEnv(
            task, num_envs=n, workers=workers, shards_per_worker=per_worker,
            autoreset_mode=mode, config=cfg,
        )
    )  # fmt: skip
    ref = AifmVectorEnv(task, num_envs=n, num_threads=1, autoreset_mode=mode, config=cfg)
    assert len(env.server_pids) == min(workers, n)
    assert env.single_observation_space == ref.single_observation_space
    assert env.observation_space == ref.observation_space
    assert env.action_space == ref.action_space
    assert env.metadata["autoreset_mode"] == mode
    assert (env.obs_fields, env.reward_terms, env.metric_names) == (
        ref.obs_fields, ref.reward_terms, ref.metric_names,
    )  # fmt: skip
    assert env.config == ref.config and env.trim == ref.trim
    o1, i1 = env.reset(seed=21)
    o2, i2 = ref.reset(seed=21)
    same(o1, o2, "reset")
    same(i1, i2, "reset infos")
    assert any(k.startswith("target_") for k in i1)
    ends = targets = 0
    for t in range(30):
        a = actions(n, t)
        r1, r2 = env.step(a), ref.step(a)
        same_step(r1, r2, t)
        ends += int(np.sum(r2[2] | r2[3]))
        targets += any(k.startswith("target_") for k in r1[4])
    assert ends >= n  # crossed autoresets
    assert targets > 0  # with target_* infos
    # a second seeded reset replays the episodes, state() matches
    same(env.reset(seed=[3 + i for i in range(n)])[0], ref.reset(seed=[3 + i for i in range(n)])[0])
    for t in range(3):
        same_step(env.step(actions(n, t)), ref.step(actions(n, t)), t)
    assert env.state(n - 1) == ref.state(n - 1)
    env.close()
    assert env.server_pids == []


@pytest.mark.parametrize(
    ("task", "mode"),
    [
        ("cruise", AutoresetMode.NEXT_STEP),
        ("tethered", AutoresetMode.SAME_STEP),
        ("heading", AutoresetMode.SAME_STEP),
    ],
)
def test_masked_reset_per_env_configs_and_errors_match(
    task: str, mode: AutoresetMode, closing
) -> None:
    n = 5
    configs = [{"max_episode_steps": 10 + i} for i in range(n)]
    env = closing(ShmVectorEnv(task, num_envs=n, workers=2, configs=configs, autoreset_mode=mode))
    ref = AifmVectorEnv(task, num_envs=n, num_threads=1, configs=configs, autoreset_mode=mode)
    # the first reset must reset every env: a mask with a False entry is refused (an all-True
    # mask is a full reset, as in Gymnasium: tests/envs/test_vec_contract.py)
    with pytest.raises(aifm.ResetNeeded):
        env.reset(seed=0, options={"reset_mask": np.arange(n) > 0})
    r1, r2 = env.reset(seed=4), ref.reset(seed=4)
    same(r1[0], r2[0], "reset")
    same(r1[1], r2[1], "reset infos")
    for t in range(14):
        same_step(env.step(actions(n, t)), ref.step(actions(n, t)), t)
    mask = np.array([False, True, False, True, False])
    seeds = [None, 9, None, 11, None]
    r1 = env.reset(seed=seeds, options={"reset_mask": mask})
    r2 = ref.reset(seed=seeds, options={"reset_mask": mask})
    same(r1[0], r2[0], "masked reset")
    same(r1[1], r2[1], "masked reset infos")
    masks = [v for k, v in r1[1].items() if k.startswith("_target_")]
    assert len(masks) == 2 and all(m.tolist() == mask.tolist() for m in masks)
    same_step(env.step(actions(n, 99)), ref.step(actions(n, 99)), 99)
    bad = np.zeros((n, 2), dtype=np.float32)
    bad[1, 0] = np.nan
    with pytest.raises(aifm.ActionError, match="env 1"):
        env.step(bad)
    with pytest.raises(aifm.ActionError, match="shape"):
        env.step(np.zeros((2, 2), dtype=np.float32))
    with pytest.raises(aifm.ConfigError, match="seed"):
        env.reset(seed=[1, 2])
    # nothing moved: still in lock-step with the reference
    same_step(env.step(actions(n, 100)), ref.step(actions(n, 100)), 100)


def test_disabled_autoreset_raises_like_the_in_process_env(closing) -> None:
    mode = AutoresetMode.DISABLED
    env = closing(ShmVectorEnv("cruise", num_envs=2, autoreset_mode=mode, max_episode_steps=3))
    ref = AifmVectorEnv("cruise", num_envs=2, autoreset_mode=mode, max_episode_steps=3)
    for e in (env, ref):
        with pytest.raises(aifm.ResetNeeded, match="reset"):
            e.step(actions(2, 0))
    same(env.reset(seed=1)[0], ref.reset(seed=1)[0])
    for t in range(3):
        same_step(env.step(actions(2, t)), ref.step(actions(2, t)), t)
    for e in (env, ref):
        with pytest.raises(aifm.ResetNeeded, match="env 0 needs a reset"):
            e.step(actions(2, 4))


def test_observations_are_read_only_views_until_copied(closing) -> None:
    env = closing(ShmVectorEnv("heading", num_envs=3))
    env.reset(seed=0)
    obs, rew, _term, _trunc, _info = env.step(actions(3, 0))
    assert not obs.flags.writeable and type(obs.base).__name__ == "ShmChunk"
    assert rew.flags.writeable and type(rew.base).__name__ != "ShmChunk"
    kept = obs.copy()
    obs2 = env.step(actions(3, 1))[0]
    # a view that is still held keeps its chunk: it never changes under the caller
    assert obs.tobytes() == kept.tobytes() and obs2.tobytes() != kept.tobytes()
    del obs, obs2
    env.copy = True
    for t in range(6):  # more steps than the server lends chunks: copies hold none
        held = env.step(actions(3, t))[0]
        assert held.flags.writeable and type(held.base).__name__ != "ShmChunk"
    env.copy = False
    keep = [env.step(actions(3, t))[0] for t in range(3)]
    with pytest.raises(ShmError, match="copy"):
        for t in range(8):
            keep.append(env.step(actions(3, t))[0])


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().split(")")[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.parametrize("server_wait", ["hybrid", "poll"])
def test_an_idle_server_blocks_instead_of_spinning(server_wait: str, closing) -> None:
    env = closing(ShmVectorEnv("heading", num_envs=2, server_wait=server_wait))
    env.reset(seed=0)
    for t in range(20):
        env.step(actions(2, t))
    (pid,) = env.server_pids
    time.sleep(1.2)  # a polling server gives up spinning after 1 s without messages
    c0 = _cpu_seconds(pid)
    time.sleep(1.0)
    assert _cpu_seconds(pid) - c0 < 0.1
    env.step(actions(2, 0))


# -------------------------------------------------------------------------------------- SB3


def test_sb3_ppo_trains_on_shm_vec_env(closing) -> None:
    from aifm.sb3 import AifmVecEnv
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    cfg = {"max_episode_steps": 4}
    venv = closing(shm.ShmVecEnv("AIFM/Cruise-v0", n_envs=2, workers=2, seed=3, env_kwargs=cfg))
    ref = AifmVecEnv("AIFM/Cruise-v0", n_envs=2, seed=3, env_kwargs=cfg)
    same(venv.reset(), ref.reset())
    for t in range(6):
        a = actions(2, t)
        r1 = (venv.step_async(a), venv.step_wait())[1]
        r2 = (ref.step_async(a), ref.step_wait())[1]
        for k in range(3):
            same(r1[k], r2[k], f"{t}/{k}")
        assert r1[0].flags.writeable  # SB3 gets copies
        assert type(r1[0].base).__name__ != "ShmChunk"
        for i1, i2 in zip(r1[3], r2[3], strict=True):
            assert i1.keys() == i2.keys()
            for key in i1:
                same(i1[key], i2[key], key)
    assert venv.env_method("state", indices=[1]) == ref.env_method("state", indices=[1])
    assert venv.seed(7) == [7, 8]
    venv.close()

    train = closing(VecMonitor(shm.ShmVecEnv("AIFM/Heading-v0", n_envs=4, workers=2, seed=0)))
    model = PPO("MlpPolicy", train, n_steps=256, batch_size=256, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=2048)
    assert model.num_timesteps >= 2048


# ----------------------------------------------------------------------------------- faults

CLIENT_SCRIPT = """
import sys, time, numpy as np
from aifm.shm import ShmVectorEnv
env = ShmVectorEnv(run_id=sys.argv[1], shards=[int(sys.argv[2])])
env.reset(seed=0)
print("STEPPING", flush=True)
t0 = time.monotonic()
while time.monotonic() - t0 < 60:
    env.step(np.zeros((env.num_envs, 2), dtype=np.float32))
"""


def start_client(procs: list, run: str, shard: int) -> subprocess.Popen:
    p = subprocess.Popen(
        [PY, "-c", CLIENT_SCRIPT, run, str(shard)], stdout=subprocess.PIPE, text=True
    )
    procs.append(p)
    line = p.stdout.readline()  # type: ignore[union-attr]
    assert line.strip() == "STEPPING", line
    return p


def test_killed_client_leaves_other_clients_served(procs, closing) -> None:
    run = run_id()
    lau = closing(
        Launcher(run, plan_shards(8, 1, 2), env="heading", quiet=False, exit_with_parent=True)
    ).start()
    a = start_client(procs, run, 0)
    b = closing(ShmVectorEnv(run_id=run, shards=[1]))
    assert b.num_envs == 4
    b.reset(seed=0)
    a.send_signal(signal.SIGKILL)
    a.wait(timeout=5)
    for t in range(50):
        b.step(actions(4, t))
    # the server notices by itself, releases the session and the dead client's ports
    deadline = time.monotonic() + 3
    while "client gone" not in lau.log_tail(0) and time.monotonic() < deadline:
        b.step(actions(4, 0))
        time.sleep(0.01)
    assert "client gone" in lau.log_tail(0)
    # the dead client's shard is free again
    t0 = time.monotonic()
    c = closing(ShmVectorEnv(run_id=run, shards=[0]))
    assert time.monotonic() - t0 < 2.0
    ref = AifmVectorEnv("heading", num_envs=8, num_threads=1)
    same(c.reset(seed=5)[0], ref.reset(seed=5)[0][:4])
    for t in range(5):
        c_out, r_out = c.step(actions(8, t)[:4]), ref.step(actions(8, t))
        same(c_out[0], r_out[0][:4])
    b.step(actions(4, 0))
    assert lau.dead() == []


def test_killed_server_raises_fast_and_reset_restarts_it(closing) -> None:
    n = 1024  # a step takes ~25 ms: the kill lands mid-step
    env = closing(ShmVectorEnv("heading", num_envs=n, timeout=1.0))
    ref = AifmVectorEnv("heading", num_envs=n, num_threads=1)
    first = env.reset(seed=11)[0].copy()
    same(first, ref.reset(seed=11)[0])
    env.step(actions(n, 0))
    (pid,) = env.server_pids
    killed: list[float] = []

    def kill() -> None:
        time.sleep(0.005)
        os.kill(pid, signal.SIGKILL)
        killed.append(time.monotonic())

    th = threading.Thread(target=kill)
    th.start()
    with pytest.raises(ServerGone, match="gone"):
        for t in range(1, 400):
            env.step(actions(n, t))
    raised = time.monotonic()
    th.join()
    assert raised - killed[0] < 1.0
    with pytest.raises(ShmError, match="reset"):
        env.step(actions(n, 0))
    # an explicit reset restarts the owned server and replays deterministically
    same(env.reset(seed=11)[0], first)
    assert env.server_pids and env.server_pids[0] != pid
    ref.reset(seed=11)
    for t in range(3):
        same_step(env.step(actions(n, t)), ref.step(actions(n, t)), t)


def test_restarted_attached_server_is_reattached_by_reset(closing) -> None:
    run = run_id()
    lau = closing(Launcher(run, plan_shards(3, 1), env="cruise")).start()
    env = closing(ShmVectorEnv(run_id=run, num_envs=3))
    ref = AifmVectorEnv("cruise", num_envs=3, num_threads=1)
    same(env.reset(seed=2)[0], ref.reset(seed=2)[0])
    lau.procs[0].kill()  # type: ignore[union-attr]
    lau.procs[0].wait()  # type: ignore[union-attr]
    with pytest.raises(ServerGone):
        env.step(actions(3, 0))
    lau.respawn_dead()
    same(env.reset(seed=2)[0], ref.reset(seed=2)[0])
    same_step(env.step(actions(3, 0)), ref.step(actions(3, 0)), 0)


def shm_files(domain: SimpleNamespace) -> set[str]:
    return {p.name for p in Path("/dev/shm").glob(domain.prefix + "*")}


def test_stale_resources_of_crashed_processes_are_cleaned(domain, procs, closing) -> None:
    run = run_id()
    before = {f for f in shm_files(domain) if not f.endswith("global_mgmt")}
    lau = Launcher(run, plan_shards(2, 1), env="heading", exit_with_parent=False).start()
    client = start_client(procs, run, 0)
    (server,) = lau.procs
    for p in (client, server):
        p.send_signal(signal.SIGKILL)  # type: ignore[union-attr]
        p.wait(timeout=5)  # type: ignore[union-attr]
    stale = {f for f in shm_files(domain) if not f.endswith("global_mgmt")} - before
    assert stale, "a crash leaves files behind"
    lau.procs = [None]
    # a new server of the same run starts over the leftovers and serves normally
    lau2 = closing(Launcher(run, plan_shards(2, 1), env="heading")).start()
    env = ShmVectorEnv(run_id=run)
    env.reset(seed=0)
    env.step(actions(2, 0))
    env.close()
    lau2.stop()
    left = {f for f in shm_files(domain) if not f.endswith("global_mgmt")} - before
    assert left == set(), left


def test_orphaned_service_configs_are_removed_at_start(domain, closing) -> None:
    """A crash while a service is being created leaves its static config without the dynamic
    part; no process can use it and opening it fails: a starting server removes it."""
    run = run_id()
    services = domain.root / "services"
    before = set(services.iterdir()) if services.exists() else set()
    lau = Launcher(run, plan_shards(2, 1), env="heading", quiet=False).start()
    saved = {p: p.read_bytes() for p in services.iterdir() if p not in before}
    assert len(saved) == 5  # ctl, act, obs and the two event services
    lau_procs = list(lau.procs)
    lau.stop(timeout=20)
    assert not any(p.exists() for p in saved), (
        [p.name for p in saved if p.exists()],
        [p.returncode for p in lau_procs],
        sorted(x.name for x in domain.root.rglob("*")),
        [log.read_text() for log in domain.root.glob(f"{run}-w*.log")],
    )
    for p, data in saved.items():  # what a crash during creation leaves behind
        p.write_bytes(data)
        p.chmod(0o400)
    closing(Launcher(run, plan_shards(2, 1), env="heading")).start()
    env = closing(ShmVectorEnv(run_id=run))
    env.reset(seed=0)
    env.step(actions(2, 0))


OWNER_SCRIPT = """
import time
from aifm.shm import ShmVectorEnv
env = ShmVectorEnv("heading", num_envs=4, workers=2)
env.reset(seed=0)
print(" ".join(map(str, env.server_pids)), flush=True)
time.sleep(60)
"""


def test_servers_of_a_killed_learner_exit(procs) -> None:
    p = subprocess.Popen([PY, "-c", OWNER_SCRIPT], stdout=subprocess.PIPE, text=True)
    procs.append(p)
    pids = [int(x) for x in p.stdout.readline().split()]  # type: ignore[union-attr]
    assert len(pids) == 2
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=5)
    deadline = time.monotonic() + 5
    alive = list(pids)
    while alive and time.monotonic() < deadline:
        time.sleep(0.05)
        alive = [q for q in alive if Path(f"/proc/{q}").exists() and not _zombie(q)]
    assert alive == []


def _zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[1].split()[0] == "Z"
    except OSError:
        return False


@needs_pypi_iceoryx2
@pytest.mark.parametrize("kind", ["v1", "layout", "attrs"])
def test_version_or_layout_mismatch_is_refused_at_connect(kind: str, procs) -> None:
    run = run_id()
    fake = subprocess.Popen(
        [PY, str(THIRD_PARTY), "--run", run, "--fake", kind],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    procs.append(fake)
    assert fake.stdout.readline().strip() == "READY"  # type: ignore[union-attr]
    t0 = time.monotonic()
    with pytest.raises(ProtocolMismatch, match="protocol|layout") as e:
        ShmVectorEnv(run_id=run, connect_timeout=2.0)
    assert time.monotonic() - t0 < 3.0
    assert run in str(e.value) or "aifm/v2" in str(e.value)
    if kind == "v1":  # a server of the previous protocol: both versions named
        assert "v1" in str(e.value) and "v2" in str(e.value), e.value
    fake.stdin.close()  # type: ignore[union-attr]
    fake.wait(timeout=5)


@needs_pypi_iceoryx2
def test_malformed_requests_get_error_replies(procs, closing) -> None:
    run = run_id()
    lau = closing(Launcher(run, plan_shards(3, 1), env="heading")).start()
    out = subprocess.run(
        [PY, str(THIRD_PARTY), "--run", run, "--steps", "2", "--malformed"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    codes = json.loads(out.stdout)["codes"]
    assert codes == {
        "short_payload": 1, "bad_n_envs": 1, "bad_seq": 4, "nan_action": 7, "unknown_op": 2,
        "bad_json": 1, "bad_seeds": 1, "bad_field": 1, "bad_config": 6, "bad_task": 6,
        "step_after": 0,
    }  # fmt: skip
    assert lau.dead() == []
    env = closing(ShmVectorEnv(run_id=run))
    env.reset(seed=0)
    env.step(actions(3, 0))


def test_a_second_learner_or_server_cannot_grab_a_shard(closing) -> None:
    env = closing(ShmVectorEnv("heading", num_envs=2))
    with pytest.raises(ShardBusy, match="in use"):
        ShmVectorEnv(run_id=env.run_id)
    with pytest.raises(ShmError, match="another aifm-server"):
        closing(Launcher(env.run_id, plan_shards(2, 1), env="heading")).start()
    env.reset(seed=0)
    env.step(actions(2, 0))


def test_shared_memory_files_belong_to_the_user_only(domain, closing) -> None:
    env = closing(ShmVectorEnv("heading", num_envs=2))
    env.reset(seed=0)
    env.step(actions(2, 0))
    assert domain.root.stat().st_mode & 0o777 == 0o700
    files = [p for p in domain.root.rglob("*") if not p.is_dir()]
    files += list(Path("/dev/shm").glob(domain.prefix + "*"))
    assert files
    loose = [(str(p), oct(p.stat().st_mode)) for p in files if p.stat().st_mode & 0o077]
    assert loose == []
    for p in domain.root.rglob("*"):
        if p.is_dir():
            assert p.stat().st_mode & 0o007 == 0, p


# ------------------------------------------------------------------------ third-party client


def tp_actions(n: int, t: int) -> np.ndarray:
    """The actions of tests/transports/shm/test_shm_thirdparty.py:actions_for for envs 0..n."""
    i = np.arange(n)
    a0 = ((i * 7 + t * 3) % 11) / 10.0 - 0.5
    a1 = ((i * 5 + t) % 13) / 12.0 - 0.5
    return np.stack([a0, a1], axis=1).astype(np.float32)


@needs_pypi_iceoryx2
def test_third_party_client_on_pypi_iceoryx2_matches(closing) -> None:
    run = run_id()
    cfg = {"max_episode_steps": 6}  # autoresets within the 20 steps: targets in the replies
    launcher = Launcher(run, plan_shards(4, 1, 2), env="heading", config_json=json.dumps(cfg))
    closing(launcher).start()
    out = subprocess.run(
        [PY, str(THIRD_PARTY), "--run", run, "--shard", "1", "--steps", "20", "--seed", "7"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    assert (res["n"], res["env_offset"], res["obs_dim"]) == (2, 2, 23)
    ref = AifmVectorEnv("heading", num_envs=4, num_threads=1, config=cfg)
    obs, info = ref.reset(seed=7)
    names = res["target_names"]
    assert names == [k for k in info if not k.startswith("_")] == [
        "target_heading_rad", "target_altitude_m",
    ]  # fmt: skip

    def rows(info: dict[str, Any]) -> bytes:
        # envs 2, 3 (shard 1): env-major rows of the targets, zero where not reset
        cols = [np.where(info[f"_{k}"], info[k], 0.0)[2:] for k in names]
        return np.stack(cols, axis=1).tobytes()

    assert bytes.fromhex(res["reset_obs"]) == obs[2:].tobytes()
    assert bytes.fromhex(res["reset_targets"]) == rows(info)
    with_targets = 0
    for t, step in enumerate(res["steps"]):
        o, r, te, tr, info = ref.step(tp_actions(4, t))
        assert bytes.fromhex(step["obs"]) == o[2:].tobytes(), t
        assert bytes.fromhex(step["rewards"]) == r[2:].tobytes(), t
        assert bytes.fromhex(step["terminated"]) == te[2:].astype(np.uint8).tobytes()
        assert bytes.fromhex(step["truncated"]) == tr[2:].astype(np.uint8).tobytes()
        reset_here = any(info.get(f"_{k}", np.zeros(4, bool))[2:].any() for k in names)
        if step["targets"] is None:
            assert not reset_here, t
        else:
            assert reset_here and bytes.fromhex(step["targets"]) == rows(info), t
            with_targets += 1
    assert with_targets >= 2


# ---------------------------------------------------------------------------- CLI, fallback


@pytest.mark.parametrize("command", [["aifm", "serve"], ["aifm.shm", "serve"]])
def test_serve_cli_hosts_a_run_that_clients_attach_to(command: list[str], procs) -> None:
    run = run_id()
    p = subprocess.Popen(
        [PY, "-m", *command, "--env", "AIFM/Cruise-v0", "--num-envs", "6",
         "--workers", "2", "--run-id", run],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    procs.append(p)
    head = p.stdout.readline()  # type: ignore[union-attr]
    assert run in head and "2 worker" in head, head
    pids = json.loads(head.split("pids ")[1])
    env = ShmVectorEnv(run_id=run, num_envs=6, autoreset_mode="same_step")
    ref = AifmVectorEnv("cruise", num_envs=6, num_threads=1, autoreset_mode=AutoresetMode.SAME_STEP)
    same(env.reset(seed=1)[0], ref.reset(seed=1)[0])
    for t in range(5):
        same_step(env.step(actions(6, t)), ref.step(actions(6, t)), t)
    env.close()
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=10) == 0
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def test_serve_config_is_inline_json_or_a_json_file(tmp_path: Path) -> None:
    from aifm.shm.serve import read_config_arg

    assert read_config_arg('{"max_episode_steps": 7}') == {"max_episode_steps": 7}
    f = tmp_path / "cfg.json"
    f.write_text('{"max_episode_steps": 9}')
    assert read_config_arg(str(f)) == {"max_episode_steps": 9}
    with pytest.raises(ConfigError, match="neither inline JSON .* nor a file"):
        read_config_arg(str(tmp_path / "missing.json"))
    f.write_text("[1]")
    with pytest.raises(ConfigError, match="must be a JSON object"):
        read_config_arg(str(f))
    f.write_text("{oops")
    with pytest.raises(ConfigError, match=r"cfg.json is not valid JSON"):
        read_config_arg(str(f))


def test_python_worker_fallback_serves_without_the_binary(monkeypatch, closing) -> None:
    monkeypatch.setattr(shm, "server_command", lambda: [PY, "-m", "aifm.shm", "worker"])
    env = closing(ShmVectorEnv("tethered", num_envs=2))
    ref = AifmVectorEnv("tethered", num_envs=2, num_threads=1)
    same(env.reset(seed=0)[0], ref.reset(seed=0)[0])
    for t in range(3):
        same_step(env.step(actions(2, t)), ref.step(actions(2, t)), t)


def test_plan_shards_splits_contiguously() -> None:
    assert plan_shards(5, 2) == [[(0, 0, 2)], [(1, 2, 3)]]
    assert plan_shards(8, 2, 2) == [[(0, 0, 2), (1, 2, 2)], [(2, 4, 2), (3, 6, 2)]]
    assert plan_shards(1, 3) == [[(0, 0, 1)]]
    with pytest.raises(aifm.ConfigError):
        plan_shards(0, 1)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"threads": -1}, r"threads \(per shard\) = -1"), ({"threads": 2000}, "0..=1024"),
     ({"spin_us": -5}, "spin_us = -5"), ({"wait": "busy"}, "wait = 'busy'")],
)  # fmt: skip
def test_server_options_are_checked_before_any_server_starts(kwargs: dict, match: str) -> None:
    """A server refusing its command line only said 'failed to start (exit code 2)'."""
    from aifm.shm import Launcher

    with pytest.raises(ConfigError, match=match):
        Launcher("r0", plan_shards(2, 1), env="heading", **kwargs)
    r = subprocess.run(
        [PY, "-m", "aifm", "serve", "--num-envs", "2", "--threads", "-1"],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert r.returncode == 2 and "threads (per shard) = -1" in r.stderr, r.stderr
