"""Throughput of aifm on Ray (``aifm.ray``) against the local native vector env, in one run.

* Vector env stepping at N envs (default 256 and 4096): ``RayVectorEnv`` with 1 and 2
  actors (one thread each) against ``AifmVectorEnv`` with 1 and 2 threads in this process.
  Cases run in interleaved rounds (``--repeat``) and report the median, as the load of a
  shared machine drifts.
* Round trip of one step at N = 1 (median, µs), and of an empty Ray actor method for
  reference: the per-call cost of Ray.
* Distributed evaluation: wall time of ``--episodes`` PID episodes locally and on 1 and 2
  actors (same episodes bit for bit; checked here too).

Starts a local Ray instance with ``--cpus`` CPUs (default: all). Prints a Markdown table and
writes ``runs/bench/ray.json``.

    python bench/bench_ray.py [--task heading] [--n 256,4096] [--seconds 2] [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import aifm
import numpy as np
import ray
from _report import finish, table
from aifm.evaluate import BaselineController, run_episodes
from aifm.ray import DistributedEvaluator, RayVectorEnv
from aifm.vector import AifmVectorEnv


class _Ping:
    def ping(self) -> None:
        return None


def rate(venv, n: int, seconds: float) -> float:
    a = np.full((n, 2), 0.1, dtype=np.float32)
    venv.step(a)  # warm-up
    t0, k = time.perf_counter(), 0
    while k < 3 or time.perf_counter() - t0 < seconds:
        venv.step(a)
        k += 1
    return n * k / (time.perf_counter() - t0)


def latency_us(venv, steps: int = 300) -> float:
    a = np.full((1, 2), 0.1, dtype=np.float32)
    venv.step(a)
    ts = []
    for _ in range(steps):
        t0 = time.perf_counter()
        venv.step(a)
        ts.append(time.perf_counter() - t0)
    return 1e6 * statistics.median(ts)


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--task", default="heading", choices=aifm.TASKS)
    p.add_argument(
        "--n",
        type=lambda x: [int(v) for v in x.split(",")],
        default=[256, 4096],
        help="env counts of the throughput cases (comma-separated)",
    )
    p.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    p.add_argument("--repeat", type=int, default=3, help="interleaved rounds (median)")
    p.add_argument("--episodes", type=int, default=100, help="episodes of the evaluation case")
    p.add_argument("--cpus", type=int, default=os.cpu_count() or 2, help="CPUs of local Ray")
    p.add_argument("--quick", action="store_true", help="one round, 1 s, 20 episodes")
    p.add_argument("--out", default="runs/bench/ray.json")
    a = p.parse_args()
    if a.quick:
        a.repeat, a.seconds, a.episodes = 1, 1.0, 20
    ray.init(num_cpus=a.cpus, include_dashboard=False, log_to_driver=False)
    t = a.task
    rows: dict[str, float] = {}
    samples: dict[str, list[float]] = {}
    for n in a.n:
        envs = {
            f"local AifmVectorEnv, N = {n}, 1 thread": AifmVectorEnv(t, num_envs=n, num_threads=1),
            f"local AifmVectorEnv, N = {n}, 2 threads": AifmVectorEnv(t, num_envs=n, num_threads=2),
            # half-CPU reservations so both pools fit at once (they step in turn, never together)
            f"RayVectorEnv, N = {n}, 1 actor": RayVectorEnv(t, n, 1, num_cpus=0.5),
            f"RayVectorEnv, N = {n}, 2 actors": RayVectorEnv(t, n, 2, num_cpus=0.5),
        }
        for v in envs.values():
            v.reset(seed=0)
        for name in envs:
            samples[name] = []
        for _ in range(a.repeat):
            for name, v in envs.items():
                samples[name].append(rate(v, n, a.seconds))
        for name in envs:
            rows[name] = statistics.median(samples[name])
        for v in envs.values():
            v.close()
    one_local = AifmVectorEnv(t, num_envs=1, num_threads=1)
    one_ray = RayVectorEnv(t, 1, 1)
    one_local.reset(seed=0)
    one_ray.reset(seed=0)
    lat = {"local N=1 step": latency_us(one_local), "Ray N=1 step": latency_us(one_ray)}
    one_ray.close()
    ping = ray.remote(_Ping).options(num_cpus=0.5).remote()
    ray.get(ping.ping.remote())
    ts = []
    for _ in range(300):
        t0 = time.perf_counter()
        ray.get(ping.ping.remote())
        ts.append(time.perf_counter() - t0)
    lat["empty Ray actor call"] = 1e6 * statistics.median(ts)
    ray.kill(ping)

    env_id = aifm.ENV_IDS[t]
    seeds = list(range(1_000_000, 1_000_000 + a.episodes))
    t0 = time.perf_counter()
    ref = run_episodes(BaselineController(env_id), env_id, seeds, num_threads=1)
    ev = {"local, 1 thread": time.perf_counter() - t0}
    for k in (1, 2):
        with DistributedEvaluator(k) as pool:
            pool.run("pid", env_id, seeds[:2])  # start-up (imports, first trim) not timed
            t0 = time.perf_counter()
            eps = pool.run("pid", env_id, seeds)
            ev[f"Ray, {k} actor(s)"] = time.perf_counter() - t0
        assert [e.to_json() for e in eps] == [e.to_json() for e in ref], "not bit-identical"
    ray.shutdown()

    print(f"\n### Ray vs local, {t}, median of {a.repeat} round(s)")
    table("case", "env-steps/s", rows)
    table("step round trip, N = 1", "µs", lat)
    table(f"evaluation, {a.episodes} PID episodes", "wall s", ev, ".2f")
    ratios: dict[str, float] = {}
    for n in a.n:
        r = {k.split(", ", 1)[0] + ", " + k.split(", ", 2)[2]: v for k, v in rows.items()
             if f"N = {n}," in k}  # fmt: skip
        ratios[f"N = {n}: Ray 1 actor / local 1 thread"] = (
            r["RayVectorEnv, 1 actor"] / r["local AifmVectorEnv, 1 thread"]
        )
        ratios[f"N = {n}: Ray 2 actors / local 2 threads"] = (
            r["RayVectorEnv, 2 actors"] / r["local AifmVectorEnv, 2 threads"]
        )
        ratios[f"N = {n}: Ray 2 actors / Ray 1 actor"] = (
            r["RayVectorEnv, 2 actors"] / r["RayVectorEnv, 1 actor"]
        )
    ratios["evaluation speed-up, 2 actors / local"] = ev["local, 1 thread"] / ev["Ray, 2 actor(s)"]
    finish(
        ratios,
        a.out,
        {
            "task": t,
            "n": a.n,
            "machine": platform.processor() or platform.machine(),
            "cpus": a.cpus,
            "load_average": os.getloadavg(),
            "throughput": rows,
            "samples": samples,
            "latency_us": lat,
            "evaluation_s": ev,
        },
    )


if __name__ == "__main__":
    main()
