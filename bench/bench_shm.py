"""Latency and throughput of the shared-memory vector env (``aifm.shm``) against the
in-process native vector env, Gymnasium's ``AsyncVectorEnv(shared_memory=True)`` and SB3's
``SubprocVecEnv``.

* Round trip (median, p99, µs) of one ``step`` at N = 1, 64, 1024 for ``ShmVectorEnv`` with
  hybrid and event waiting, reported three ways: the whole ``ShmVectorEnv.step`` (with the
  Gymnasium info dicts), the raw client call (``ShmClient.step``), and the transport overhead
  (raw round trip minus the server's own stepping time, which the server reports per step);
  and the in-process ``AifmVectorEnv.step`` at the same N.
* Throughput (env-steps/s) at N = 256: ``ShmVectorEnv`` (1 and 2 workers, hybrid and event),
  the native vector env (1 and 2 threads), ``AsyncVectorEnv`` with one (forked) process per
  env at ``--async-n`` (default 256) envs, and ``SubprocVecEnv`` at ``--subproc-n`` (default
  8: it starts its processes with forkserver, each importing aifm; more processes only slow it
  down per env, so this flatters it). Throughput cases run in interleaved rounds
  (``--repeat``) and report the median, since the load of a shared machine drifts.

Prints a Markdown table and writes ``runs/bench/shm.json``. Run it with ``nice`` on a shared
machine; pin with ``taskset`` for stable spinning numbers.

    python bench/bench_shm.py [--task heading] [--seconds 2] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from typing import Any

import aifm
import gymnasium as gym
import numpy as np
from _report import finish, table
from aifm.shm import ShmVectorEnv
from aifm.vector import AifmVectorEnv


def lat_stats(ns: np.ndarray) -> dict[str, float]:
    us = ns / 1e3
    return {
        "median_us": round(float(np.median(us)), 2),
        "p99_us": round(float(np.percentile(us, 99)), 2),
    }


def steps_for(n: int, quick: bool) -> int:
    base = 3000 if n <= 64 else 300
    return base // 4 if quick else base


def bench_latency_shm(task: str, n: int, wait: str, steps: int) -> dict[str, Any]:
    env = ShmVectorEnv(task, num_envs=n, workers=1, wait=wait)
    try:
        env.reset(seed=0)
        a = np.zeros((n, 2), dtype=np.float32)
        client = env.client
        warm = max(50, steps // 10)
        raw = np.empty(steps, dtype=np.int64)
        comp = np.empty(steps, dtype=np.int64)
        for i in range(warm + steps):
            t0 = time.perf_counter_ns()
            out = client.step(a)
            t1 = time.perf_counter_ns()
            del out
            if i >= warm:
                raw[i - warm] = t1 - t0
                comp[i - warm] = client.last_compute_ns[0]
        full = np.empty(steps, dtype=np.int64)
        for i in range(warm + steps):
            t0 = time.perf_counter_ns()
            r = env.step(a)
            t1 = time.perf_counter_ns()
            del r
            if i >= warm:
                full[i - warm] = t1 - t0
    finally:
        env.close()
    return {
        "vector_env": lat_stats(full),
        "raw_client": lat_stats(raw),
        "server_compute": lat_stats(comp),
        "transport": lat_stats(raw - comp),
    }


def bench_latency_native(task: str, n: int, steps: int) -> dict[str, float]:
    env = AifmVectorEnv(task, num_envs=n, num_threads=1)
    env.reset(seed=0)
    a = np.zeros((n, 2), dtype=np.float32)
    warm = max(50, steps // 10)
    ns = np.empty(steps, dtype=np.int64)
    for i in range(warm + steps):
        t0 = time.perf_counter_ns()
        env.step(a)
        t1 = time.perf_counter_ns()
        if i >= warm:
            ns[i - warm] = t1 - t0
    return lat_stats(ns)


def timed(step, n_envs: int, seconds: float, min_steps: int = 3) -> float:
    step()
    t0, k = time.perf_counter(), 0
    while k < min_steps or time.perf_counter() - t0 < seconds:
        step()
        k += 1
    return n_envs * k / (time.perf_counter() - t0)


def thr_shm(task: str, n: int, workers: int, wait: str, seconds: float) -> float:
    env = ShmVectorEnv(task, num_envs=n, workers=workers, wait=wait)
    try:
        env.reset(seed=0)
        a = np.full((n, 2), 0.1, dtype=np.float32)
        return timed(lambda: env.step(a), n, seconds)
    finally:
        env.close()


def thr_native(task: str, n: int, threads: int, seconds: float) -> float:
    env = AifmVectorEnv(task, num_envs=n, num_threads=threads)
    env.reset(seed=0)
    a = np.full((n, 2), 0.1, dtype=np.float32)
    return timed(lambda: env.step(a), n, seconds)


def thr_async(task: str, n: int, seconds: float) -> float:
    venv = gym.vector.AsyncVectorEnv(
        [lambda: aifm.AifmEnv(task) for _ in range(n)], shared_memory=True
    )
    try:
        venv.reset(seed=0)
        a = np.full((n, 2), 0.1, dtype=np.float32)
        return timed(lambda: venv.step(a), n, seconds)
    finally:
        venv.close()


def thr_subproc(task: str, n: int, seconds: float) -> float:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = SubprocVecEnv([lambda: aifm.AifmEnv(task) for _ in range(n)])
    try:
        venv.reset()
        a = np.full((n, 2), 0.1, dtype=np.float32)

        def step() -> None:
            venv.step_async(a)
            venv.step_wait()

        return timed(step, n, seconds)
    finally:
        venv.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--task", default="heading")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--throughput-n", type=int, default=256)
    ap.add_argument("--async-n", type=int, default=256, help="envs (= processes) of AsyncVectorEnv")
    ap.add_argument(
        "--subproc-n",
        type=int,
        default=8,
        help="envs (= processes) of SubprocVecEnv (forkserver: each one imports aifm)",
    )
    ap.add_argument("--repeat", type=int, default=3, help="interleaved throughput rounds")
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    ap.add_argument("--out", default="runs/bench/shm.json")
    args = ap.parse_args()
    t, s = args.task, args.seconds * (0.25 if args.quick else 1.0)
    res: dict[str, Any] = {
        "task": t,
        "machine": f"{platform.machine()}, {os.cpu_count()} cpus, {platform.python_version()}",
        "load_average_at_start": os.getloadavg(),
        "latency": {},
        "throughput": {},
    }
    for n in (1, 64, 1024):
        steps = steps_for(n, args.quick)
        row: dict[str, Any] = {"native": bench_latency_native(t, n, steps)}
        for wait in ("hybrid", "event"):
            row[wait] = bench_latency_shm(t, n, wait, steps)
        res["latency"][n] = row
        print(f"latency N={n}: {json.dumps(row)}", flush=True)
    n, an, bn = args.throughput_n, args.async_n, args.subproc_n
    cases: dict[str, Any] = {
        "native, 1 thread": lambda: thr_native(t, n, 1, s),
        "native, 2 threads": lambda: thr_native(t, n, 2, s),
    }
    for workers in (1, 2):
        for wait in ("hybrid", "event"):
            cases[f"shm, {workers} worker(s), {wait}"] = lambda w=workers, m=wait: thr_shm(
                t, n, w, m, s
            )
    cases[f"AsyncVectorEnv(shared_memory=True), {an} procs"] = lambda: thr_async(t, an, s)
    cases[f"SB3 SubprocVecEnv, {bn} procs"] = lambda: thr_subproc(t, bn, s)
    # interleaved rounds, median per case: the machine's load drifts during a run
    runs: dict[str, list[float]] = {k: [] for k in cases}
    for r in range(args.repeat):
        for k, fn in cases.items():
            runs[k].append(fn())
            print(f"throughput round {r} {k}: {runs[k][-1]:,.0f} env-steps/s", flush=True)
    thr = res["throughput"]
    for k, v in runs.items():
        thr[k] = float(np.median(v))
    res["throughput_runs"] = runs
    res["load_average"] = os.getloadavg()

    best_shm = max(v for k, v in thr.items() if k.startswith("shm, 2"))
    ratios = {
        "shm (2 workers) / native (2 threads)": best_shm / thr["native, 2 threads"],
        "shm (1 worker) / native (1 thread)": max(
            thr["shm, 1 worker(s), hybrid"], thr["shm, 1 worker(s), event"]
        )
        / thr["native, 1 thread"],
        "shm (2 workers) / AsyncVectorEnv": best_shm
        / thr[f"AsyncVectorEnv(shared_memory=True), {an} procs"],
        "shm (2 workers) / SubprocVecEnv": best_shm / thr[f"SB3 SubprocVecEnv, {bn} procs"],
    }
    res["ratios"] = ratios

    print(f"\n### Round trip per step, task {t} (median / p99, µs)\n")
    print(
        "| N | native step | shm hybrid: step · raw · transport "
        "| shm event: step · raw · transport | server compute |"
    )
    print("|---|---|---|---|---|")
    for n, row in res["latency"].items():

        def f(x: dict[str, float]) -> str:
            return f"{x['median_us']:.1f} / {x['p99_us']:.0f}"

        h, e = row["hybrid"], row["event"]
        print(
            f"| {n} | {f(row['native'])} | {f(h['vector_env'])} · {f(h['raw_client'])} · "
            f"{f(h['transport'])} | {f(e['vector_env'])} · {f(e['raw_client'])} · "
            f"{f(e['transport'])} | {f(h['server_compute'])} |"
        )
    print(f"\n### Throughput at N = {args.throughput_n} (env-steps/s)")
    table("path", "env-steps/s", thr)
    finish(ratios, args.out, res)
    print(f"\nwritten to {args.out}")


if __name__ == "__main__":
    main()
