"""Serving a run from this process: start its ``aifm-server`` processes and supervise them
until SIGINT/SIGTERM (``aifm serve``, ``python -m aifm.shm serve``)."""

from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path
from typing import Any

from .._errors import ConfigError
from ..config import to_json
from ..envs.registry import task_of
from .vector import Launcher, domain, new_run_id, plan_shards

__all__ = ["read_config_arg", "serve"]


def serve(
    env: str = "AIFM/Heading-v0",
    num_envs: int = 1,
    workers: int = 1,
    shards_per_worker: int = 1,
    threads: int = 1,
    run_id: str | None = None,
    config: dict[str, Any] | None = None,
    autoreset: str = "next_step",
    wait: str = "hybrid",
    spin_us: int = 100,
    restart: bool = False,
    out: Any = None,
) -> int:
    """Start the servers of a run and supervise them until SIGINT/SIGTERM (blocking).
    Prints the run id and how to attach. Returns the exit status."""
    out = out or sys.stdout
    task = task_of(env)
    run_id = run_id or new_run_id()
    plan = plan_shards(num_envs, workers, shards_per_worker)
    launcher = Launcher(
        run_id,
        plan,
        env=task,
        config_json=to_json(config or {}),
        autoreset=autoreset,
        threads=threads,
        wait=wait,
        spin_us=spin_us,
        exit_with_parent=True,
        quiet=False,
        log_to_file=False,
    )
    stop = {"flag": False}

    def handler(signum: int, frame: Any) -> None:
        stop["flag"] = True

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        launcher.start()
        print(
            f"aifm serve: run {run_id}: {num_envs} x {task} envs in {launcher.num_shards} shard(s) "
            f"on {len(plan)} worker(s), pids {launcher.pids}\n"
            f"attach with aifm.shm.ShmVectorEnv(run_id={run_id!r}) "
            f"(protocol v{domain()['version']}, root {domain()['root']})",
            file=out,
            flush=True,
        )
        while not stop["flag"]:
            time.sleep(0.2)
            dead = launcher.dead()
            if dead and restart:
                print(f"aifm serve: workers {dead} died; restarting", file=out, flush=True)
                launcher.respawn_dead()
            elif dead:
                print(f"aifm serve: workers {dead} died; stopping", file=out, flush=True)
                return 1
        return 0
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        for p in launcher.procs:
            if p is not None and p.poll() is None:
                p.terminate()
        launcher.stop()


def read_config_arg(text: str) -> dict[str, Any]:
    """The env config overrides of ``--config``: inline JSON or the path of a JSON file."""
    where = "--config"
    if not text.lstrip().startswith("{"):
        path = Path(text)
        if not path.is_file():
            raise ConfigError(f"--config {text!r} is neither inline JSON ({{...}}) nor a file")
        text, where = path.read_text(), f"--config {path}"
    try:
        config = json.loads(text)
    except json.JSONDecodeError as e:
        raise ConfigError(f"{where} is not valid JSON: {e}") from e
    if not isinstance(config, dict):
        raise ConfigError(f"{where} must be a JSON object of env config overrides")
    return config
