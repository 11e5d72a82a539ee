"""Throughput of every way of stepping aifm environments, measured in one run.

Env-steps per second (wall clock) for: a single ``AifmEnv`` in a Python loop; Gymnasium's
``SyncVectorEnv`` and ``AsyncVectorEnv(shared_memory=True)`` (2 workers); SB3's
``SubprocVecEnv`` (2 workers); the native vector env at N = 1, 16, 256, 4096 with 1 and 2
threads; and the pure-Rust batch with no Python in the loop. Prints a Markdown table with the
ratios the issues ask for and writes ``runs/bench/envs.json``.

    python bench/bench_envs.py [--task heading] [--seconds 2] [--quick]
"""

from __future__ import annotations

import argparse
import platform
import time

import aifm
import gymnasium as gym
import numpy as np
from _report import finish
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


def bench_native(task: str, n: int, threads: int, seconds: float) -> float:
    venv = AifmVectorEnv(task, num_envs=n, num_threads=threads)
    venv.reset(seed=0)
    a = np.full((n, 2), 0.1, dtype=np.float32)
    return timed(lambda: venv.step(a), n, seconds)


def bench_rust(task: str, n: int, threads: int, seconds: float) -> float:
    # calibrate the step count to roughly `seconds`
    rate = aifm._core.bench_batch(task, n, threads, 3)
    steps = max(3, int(rate * seconds / n))
    return aifm._core.bench_batch(task, n, threads, steps)


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--task", default="heading", choices=aifm.TASKS)
    p.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    p.add_argument("--quick", action="store_true", help="skip N = 4096 and the process-based peers")
    p.add_argument("--out", default="runs/bench/envs.json")
    a = p.parse_args()
    t, s = a.task, a.seconds
    rows: list[tuple[str, float]] = []

    def add(name: str, rate: float) -> float:
        rows.append((name, rate))
        print(f"{name:<48} {rate:>12,.0f} env-steps/s", flush=True)
        return rate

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
    rust: dict[int, float] = {}
    for th in (1, 2):
        rust[th] = add(f"pure-Rust batch, N = 256, {th} thread(s)", bench_rust(t, 256, th, s))
    ratios = {
        "native N=256 (2 threads) / pure Rust (2 threads)": native[(256, 2)] / rust[2],
        "native N=256 (2 threads) / AsyncVectorEnv": native[(256, 2)] / asyncr,
        "native N=256: 2 threads / 1 thread": native[(256, 2)] / native[(256, 1)],
        "pure Rust N=256: 2 threads / 1 thread": rust[2] / rust[1],
        "native N=256 (2 threads) / single AifmEnv": native[(256, 2)] / single,
    }
    finish(
        ratios,
        a.out,
        {"task": t, "machine": platform.processor() or platform.machine(), "rows": rows},
    )


if __name__ == "__main__":
    main()
