"""Throughput of every way of stepping aifm environments, measured in one run.

Env-steps per second (wall clock) for: a single ``AifmEnv`` in a Python loop; Gymnasium's
``SyncVectorEnv`` and ``AsyncVectorEnv(shared_memory=True)`` (2 workers); SB3's
``SubprocVecEnv`` (2 workers); the native vector env at N = 1, 16, 256, 4096 with 1 and 2
threads; the async (EnvPool-style ``send``/``recv``) native env at N = 256; the pure-Rust
batch with no Python in the loop at N = 256 and 4096. References in the same run, when the
``bench`` extra is installed (``pip install 'aifm[bench]'``; skipped, and said so, when
absent): gymnasium's MuJoCo ``HalfCheetah-v5`` (one env, Python loop) and EnvPool's
``HalfCheetah-v5`` and ``Pendulum-v1`` (64 envs, 1 thread). Prints a Markdown table with the
ratios issue 18 asks for and writes ``runs/bench/envs.json``.

    python bench/bench_envs.py [--task heading] [--version 1] [--seconds 2] [--quick]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import time

import aifm
import gymnasium as gym
import numpy as np
from _report import finish
from aifm.envs import AifmAsyncVectorEnv
from aifm.vector import AifmVectorEnv


def timed(step, n_envs: int, seconds: float, min_steps: int = 3) -> float:
    step()  # warm-up
    t0, k = time.perf_counter(), 0
    while k < min_steps or time.perf_counter() - t0 < seconds:
        step()
        k += 1
    return n_envs * k / (time.perf_counter() - t0)


def bench_single(task: str, seconds: float) -> float:
    env = aifm.AifmEnv(task)
    env.reset(seed=0)
    a = np.array([0.1, 0.2], dtype=np.float32)

    def step() -> None:
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()

    return timed(step, 1, seconds)


def bench_gym_vector(cls, task: str, n: int, seconds: float, **kw) -> float:
    venv = cls([lambda: aifm.AifmEnv(task) for _ in range(n)], **kw)
    venv.reset(seed=0)
    a = np.full((n, 2), 0.1, dtype=np.float32)
    r = timed(lambda: venv.step(a), n, seconds)
    venv.close()
    return r


def bench_subproc(task: str, n: int, seconds: float) -> float:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = SubprocVecEnv([lambda: aifm.AifmEnv(task) for _ in range(n)])
    venv.reset()
    a = np.full((n, 2), 0.1, dtype=np.float32)
    r = timed(lambda: venv.step(a), n, seconds)
    venv.close()
    return r


def bench_async(task: str, n: int, batch: int, threads: int, seconds: float) -> float:
    """The async native env driven EnvPool's way: recv a batch, send its actions back."""
    venv = AifmAsyncVectorEnv(task, num_envs=n, batch_size=batch, num_threads=threads)
    venv.async_reset(seed=0)
    a = np.full((batch, 2), 0.1, dtype=np.float32)

    def step() -> None:
        info = venv.recv()[4]
        venv.send(a, info["env_id"])

    r = timed(step, batch, seconds)
    venv.close()
    return r


def bench_mujoco(seconds: float) -> float | None:
    """Gymnasium's MuJoCo HalfCheetah-v5, one env in a Python loop (None without mujoco)."""
    if importlib.util.find_spec("mujoco") is None:
        return None
    env = gym.make("HalfCheetah-v5")
    env.reset(seed=0)
    a = np.full(env.action_space.shape, 0.1, dtype=np.float32)

    def step() -> None:
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()

    r = timed(step, 1, seconds)
    env.close()
    return r


def bench_envpool(env_id: str, n: int, seconds: float) -> float | None:
    """EnvPool's ``env_id``, ``n`` envs on one thread, synchronous (None without envpool)."""
    if importlib.util.find_spec("envpool") is None:
        return None
    import envpool

    env = envpool.make(env_id, env_type="gymnasium", num_envs=n, batch_size=n, num_threads=1)
    env.reset()
    a = np.zeros((n, *env.action_space.shape), dtype=np.float32)
    r = timed(lambda: env.step(a), n, seconds)
    env.close()
    return r


def bench_native(task: str, n: int, threads: int, seconds: float) -> float:
    venv = AifmVectorEnv(task, num_envs=n, num_threads=threads)
    venv.reset(seed=0)
    a = np.full((n, 2), 0.1, dtype=np.float32)
    return timed(lambda: venv.step(a), n, seconds)


def bench_rust(task: str, n: int, threads: int, seconds: float) -> float:
    # calibrate the step count to roughly `seconds`
    from aifm.envs.registry import task_of, version_of

    cfg = json.dumps({"version": version_of(task)})
    rate = aifm._core.bench_batch(task_of(task), n, threads, 3, cfg)
    steps = max(3, int(rate * seconds / n))
    return aifm._core.bench_batch(task_of(task), n, threads, steps, cfg)


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--task", default="heading", choices=aifm.TASKS)
    p.add_argument("--version", type=int, default=1, help="configuration version of the env id")
    p.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    p.add_argument("--quick", action="store_true", help="skip N = 4096 and the process-based peers")
    p.add_argument("--out", default="runs/bench/envs.json")
    a = p.parse_args()
    from aifm.envs.registry import ENV_IDS

    t, s = ENV_IDS[a.task].replace("-v0", f"-v{a.version}"), a.seconds
    print(f"env id {t}", flush=True)
    rows: list[tuple[str, float]] = []

    def add(name: str, rate: float | None, extra: str = "bench") -> float:
        if rate is None:
            print(f"{name:<48} skipped: the '{extra}' extra is not installed", flush=True)
            return float("nan")
        rows.append((name, rate))
        print(f"{name:<48} {rate:>12,.0f} env-steps/s", flush=True)
        return rate

    mujoco = add("gymnasium MuJoCo HalfCheetah-v5, 1 env, Python loop", bench_mujoco(s))
    add("EnvPool HalfCheetah-v5, 64 envs, 1 thread", bench_envpool("HalfCheetah-v5", 64, s))
    add("EnvPool Pendulum-v1, 64 envs, 1 thread", bench_envpool("Pendulum-v1", 64, s))

    single = add("AifmEnv, Python loop", bench_single(t, s))
    add("SyncVectorEnv, 16 envs", bench_gym_vector(gym.vector.SyncVectorEnv, t, 16, s))
    asyncr = float("nan")
    if not a.quick:
        asyncr = add(
            "AsyncVectorEnv(shared_memory=True), 2 workers",
            bench_gym_vector(gym.vector.AsyncVectorEnv, t, 2, s, shared_memory=True),
        )
        add("SB3 SubprocVecEnv, 2 workers", bench_subproc(t, 2, s))
    sizes = [1, 16, 256] + ([] if a.quick else [4096])
    native: dict[tuple[int, int], float] = {}
    for n in sizes:
        for th in (1, 2):
            native[(n, th)] = add(
                f"native vector env, N = {n}, {th} thread(s)", bench_native(t, n, th, s)
            )
    for th in (1, 2):
        add(
            f"async native env, N = 256, batch 128, {th} thread(s)", bench_async(t, 256, 128, th, s)
        )
    rust: dict[tuple[int, int], float] = {}
    for n in [256] + ([] if a.quick else [4096]):
        for th in (1, 2):
            rust[(n, th)] = add(
                f"pure-Rust batch, N = {n}, {th} thread(s)", bench_rust(t, n, th, s)
            )
    big = (
        {}
        if a.quick
        else {
            "native N=4096: 2 threads / 1 thread (target >= 1.85)": native[(4096, 2)]
            / native[(4096, 1)],
            "pure Rust N=4096: 2 threads / 1 thread": rust[(4096, 2)] / rust[(4096, 1)],
        }
    )
    ratios = {
        "native N=256 (1 thread) / MuJoCo HalfCheetah-v5 (target >= 15)": native[(256, 1)] / mujoco,
        "native N=256 (1 thread) / pure Rust (1 thread) (target >= 0.95)": native[(256, 1)]
        / rust[(256, 1)],
        "native N=256 (2 threads) / pure Rust (2 threads)": native[(256, 2)] / rust[(256, 2)],
        "native N=256 (2 threads) / AsyncVectorEnv": native[(256, 2)] / asyncr,
        "native N=256: 2 threads / 1 thread (target >= 1.85)": native[(256, 2)] / native[(256, 1)],
        "pure Rust N=256: 2 threads / 1 thread": rust[(256, 2)] / rust[(256, 1)],
        **big,
        "native N=256 (2 threads) / single AifmEnv": native[(256, 2)] / single,
    }
    finish(
        ratios,
        a.out,
        {"task": t, "machine": platform.processor() or platform.machine(), "rows": rows},
    )


if __name__ == "__main__":
    main()
