"""Vector environments served over shared memory (iceoryx2) by ``aifm-server`` processes.

``ShmVectorEnv("AIFM/Heading-v0", num_envs=256, workers=2)`` starts two server processes,
each stepping half of the envs in Rust, and talks to them through zero-copy shared memory; it
is a Gymnasium ``VectorEnv`` with the spaces, autoreset semantics (``NEXT_STEP``,
``SAME_STEP``) and infos of :class:`aifm.envs.vector.AifmVectorEnv`, and for the same seeds its
results are bit-identical to it whatever the number of workers (env ``i`` gets seed
``s + i``). ``ShmVectorEnv(run_id=...)`` attaches to servers started elsewhere, e.g. by::

    python -m aifm.shm serve --env AIFM/Heading-v0 --num-envs 256 --workers 2 --run-id myrun

:class:`ShmVecEnv` is the stable-baselines3 ``VecEnv`` (the semantics of
:class:`aifm.sb3.AifmVecEnv`).

Buffers: with one shard and ``copy=False`` (the default) the observation array returned by
``step`` is a read-only view of the shared-memory chunk, valid at least until the next step
(it stays intact while you hold it, but the server lends only a few chunks: keep copies if you
keep observations, or pass ``copy=True``). Rewards, flags and infos are always fresh arrays.
:class:`ShmVecEnv` always copies (SB3 keeps references to observations).

Faults: a server that dies makes ``step``/``reset`` raise :class:`ServerGone` within
``timeout`` (default 1 s); ``reset()`` then reconnects (restarting the servers this object
owns) and resets the envs. The wire protocol is in ``docs/shm_protocol.md``.
"""

from __future__ import annotations

import atexit
import json
import os
import secrets
import selectors
import shutil
import subprocess
import sys
import time
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from .. import _core
from .._errors import ConfigError
from .._validate import check_int
from ..config import build_overrides, to_json
from ..envs.registry import task_of, versioned
from ..envs.shards import shard_sizes
from ..envs.vector import MODE_NAMES, AifmVectorEnv, resolve_modes
from ..errors import ProtocolMismatch, ServerGone, ShardBusy, ShmError, ShmTimeout

__all__ = [
    "Launcher",
    "ProtocolMismatch",
    "ServerGone",
    "ShardBusy",
    "ShmError",
    "ShmOptions",
    "ShmTimeout",
    "ShmVectorEnv",
    "bundled_server",
    "domain",
    "new_run_id",
    "plan_shards",
    "server_command",
]


def new_run_id() -> str:
    """A fresh random run id."""
    return "r" + secrets.token_hex(6)


def plan_shards(
    num_envs: int, workers: int, shards_per_worker: int = 1
) -> list[list[tuple[int, int, int]]]:
    """Split ``num_envs`` envs over ``workers`` processes with ``shards_per_worker`` shards
    each: a list (per worker) of ``(shard index, first env, number of envs)``, envs contiguous
    in shard order."""
    if not isinstance(num_envs, int) or num_envs < 1:
        raise ConfigError(f"num_envs = {num_envs!r} must be a positive integer")
    if not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"workers = {workers!r} must be a positive integer")
    if not isinstance(shards_per_worker, int) or shards_per_worker < 1:
        raise ConfigError(f"shards_per_worker = {shards_per_worker!r} must be a positive integer")
    total = min(workers * shards_per_worker, num_envs)
    shards, first = [], 0
    for j, n in enumerate(shard_sizes(num_envs, total)):
        shards.append((j, first, n))
        first += n
    per = -(-total // workers)
    return [
        shards[k * per : (k + 1) * per] for k in range(workers) if shards[k * per : (k + 1) * per]
    ]


def bundled_server() -> Path:
    """Where a wheel ships the ``aifm-server`` binary: ``aifm/bin/aifm-server`` inside the
    installed package (``make wheel`` puts it there; a source checkout has none)."""
    return Path(str(resources.files("aifm"))) / "bin" / "aifm-server"


def server_command() -> list[str]:
    """How to start a server: ``$AIFM_SERVER``, the binary bundled in the wheel
    (:func:`bundled_server`), the workspace's ``target/release/aifm-server``, ``aifm-server``
    on PATH, or (fallback) this Python running the server loop of the extension module."""
    env = os.environ.get("AIFM_SERVER")
    if env:
        return [env]
    bundled = bundled_server()
    if bundled.is_file() and os.access(bundled, os.X_OK):
        return [str(bundled)]
    here = Path(__file__).resolve()
    for root in here.parents[:4]:
        cand = root / "target" / "release" / "aifm-server"
        if cand.is_file() and os.access(cand, os.X_OK):
            return [str(cand)]
    found = shutil.which("aifm-server")
    if found:
        return [found]
    return [sys.executable, "-m", "aifm.shm", "worker"]


def domain() -> dict[str, Any]:
    """Protocol version, layout tag, header sizes and this user's shm root and file prefix."""
    return dict(_core.shm_protocol())


_LIVE_LAUNCHERS: weakref.WeakSet[Launcher] = weakref.WeakSet()


@atexit.register
def _stop_all() -> None:
    for launcher in list(_LIVE_LAUNCHERS):
        launcher.stop(timeout=1.0)


class Launcher:
    """Starts and supervises the server processes of one run.

    Args:
        run_id: the run id (also in every service name).
        plan: per worker, its shards ``(index, first env, number of envs)`` (see
            :func:`plan_shards`).
        env: env id or task the servers build at start (None: clients send MAKE).
        config_json: JSON overrides of the task configuration.
        autoreset: ``next_step``, ``same_step`` or ``disabled``.
        threads: threads per shard.
        wait: server waiting strategy (``hybrid``, ``event``, ``poll``).
        spin_us: server spin budget [µs].
        exit_with_parent: servers exit when this process dies.
        ready_timeout: seconds to wait for every server to be ready.
        quiet: servers log only errors.
        log_to_file: server stderr goes to ``<shm root>/<run>-w<k>.log`` (removed after a
            clean exit) instead of this process's stderr.
    """

    def __init__(
        self,
        run_id: str,
        plan: list[list[tuple[int, int, int]]],
        env: str | None = None,
        config_json: str = "{}",
        autoreset: str = "next_step",
        threads: int = 1,
        wait: str = "hybrid",
        spin_us: int = 100,
        exit_with_parent: bool = True,
        ready_timeout: float = 60.0,
        quiet: bool = True,
        log_to_file: bool = True,
    ) -> None:
        # checked here: a server refusing its command line only says "exit code 2"
        threads = check_int("threads (per shard)", threads, 0, 1024)
        spin_us = check_int("spin_us", spin_us, 0, 10_000_000)
        if wait not in ("hybrid", "event", "poll"):
            raise ConfigError(f"wait = {wait!r} must be 'hybrid', 'event' or 'poll'")
        self.run_id = run_id
        self.plan = plan
        self.num_shards = sum(len(p) for p in plan)
        self.total_envs = sum(n for p in plan for (_, _, n) in p)
        self._base = server_command()
        self._common = ["--run-id", run_id, "--num-shards", str(self.num_shards)]
        self._common += ["--total-envs", str(self.total_envs)]
        if env is not None:
            self._common += ["--env", env, "--config-json", config_json]
        self._common += ["--autoreset", autoreset, "--threads", str(threads)]
        self._common += ["--wait", wait, "--spin-us", str(int(spin_us))]
        if exit_with_parent:
            self._common.append("--exit-with-parent")
        if quiet:
            self._common.append("--quiet")
        self.ready_timeout = ready_timeout
        self.log_to_file = log_to_file
        self.procs: list[subprocess.Popen[bytes] | None] = [None] * len(plan)
        self._logs: list[Path | None] = [None] * len(plan)
        _LIVE_LAUNCHERS.add(self)

    def _argv(self, k: int) -> list[str]:
        argv = list(self._base) + self._common
        for idx, off, n in self.plan[k]:
            argv += ["--shard", f"{idx}:{off}:{n}"]
        return argv

    def _log_path(self, k: int) -> Path:
        root = Path(domain()["root"])
        root.mkdir(mode=0o700, parents=True, exist_ok=True)
        return root / f"{self.run_id}-w{k}.log"

    def start(self, workers: Sequence[int] | None = None) -> Launcher:
        """Start the given workers (default: all) and wait until each prints READY."""
        ks = list(range(len(self.plan))) if workers is None else list(workers)
        for k in ks:
            if not self.log_to_file:
                self.procs[k] = subprocess.Popen(
                    self._argv(k), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE
                )
                continue
            log = self._log_path(k)
            self._logs[k] = log
            fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(fd, "wb") as err:
                self.procs[k] = subprocess.Popen(
                    self._argv(k), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=err
                )
        deadline = time.monotonic() + self.ready_timeout
        try:
            for k in ks:
                self._await_ready(k, deadline)
        except BaseException:
            self.stop(timeout=1.0)
            raise
        return self

    def _await_ready(self, k: int, deadline: float) -> None:
        p = self.procs[k]
        assert p is not None and p.stdout is not None
        sel = selectors.DefaultSelector()
        sel.register(p.stdout, selectors.EVENT_READ)
        buf = b""
        try:
            while b"\n" not in buf:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise ShmTimeout(f"server worker {k} of run {self.run_id} not ready in time")
                if not sel.select(timeout=min(left, 0.2)):
                    if p.poll() is not None:
                        break
                    continue
                chunk = os.read(p.stdout.fileno(), 4096)
                if not chunk:
                    break
                buf += chunk
        finally:
            sel.close()
        if not buf.startswith(b"READY"):
            p.wait(timeout=5)
            detail = (self.log_tail(k) or buf.decode(errors="replace")).strip()
            raise ShmError(
                f"server worker {k} of run {self.run_id} failed to start "
                f"(exit code {p.returncode})" + (f": {detail}" if detail else "")
            )
        p.stdout.close()

    def log_tail(self, k: int, lines: int = 20) -> str:
        """The end of worker ``k``'s stderr log."""
        log = self._logs[k]
        try:
            return "\n".join(log.read_text(errors="replace").splitlines()[-lines:]) if log else ""
        except OSError:
            return ""

    @property
    def pids(self) -> list[int]:
        """Process ids of the running workers."""
        return [p.pid for p in self.procs if p is not None and p.poll() is None]

    def dead(self) -> list[int]:
        """Indices of the workers that are not running."""
        return [k for k, p in enumerate(self.procs) if p is None or p.poll() is not None]

    def respawn_dead(self) -> list[int]:
        """Restart the workers that died; returns their indices."""
        ks = self.dead()
        for k in ks:
            p = self.procs[k]
            if p is not None:
                p.wait()
        if ks:
            self.start(ks)
        return ks

    def stop(self, timeout: float = 6.0, graceful: bool = False) -> None:
        """Stop every worker with SIGTERM (after waiting up to ``timeout / 2`` for workers
        already shutting down if ``graceful``), then SIGKILL after ``timeout / 2``; remove the
        logs of workers that exited cleanly."""
        procs = [p for p in self.procs if p is not None]
        deadline = time.monotonic() + (timeout / 2 if graceful else 0.0)
        for p in procs:
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.terminate()
        deadline = time.monotonic() + timeout / 2
        for p in procs:
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for k, proc in enumerate(self.procs):
            log = self._logs[k]
            if proc is not None and proc.returncode == 0 and log is not None:
                log.unlink(missing_ok=True)
        self.procs = [None] * len(self.plan)
        _LIVE_LAUNCHERS.discard(self)


class _ShmBatch:
    """The interface of ``aifm._core.BatchEnv`` over shared memory, with reconnection."""

    def __init__(
        self, client: Any, spec: dict[str, Any], launcher: Launcher | None, owned: bool
    ) -> None:
        self.client = client
        self.spec = spec
        self.launcher = launcher
        self.owned = owned
        self.infos = [json.loads(s) for s in client.make(json.dumps(spec))]
        self.step = client.step
        # the target_* of the envs reset by the last reply (AifmVectorEnv._target_info)
        self.targets = client.targets

    @property
    def info(self) -> dict[str, Any]:
        return self.infos[0]

    @property
    def env_offset(self) -> int:
        return int(self.infos[0]["env_offset"])

    @property
    def num_envs(self) -> int:
        return int(self.client.num_envs)

    @property
    def obs_dim(self) -> int:
        return int(self.client.obs_dim)

    @property
    def num_threads(self) -> int:
        return int(self.client.num_threads)

    def reconnect(self) -> None:
        if self.launcher is not None:
            self.launcher.respawn_dead()
        self.client.reconnect()
        self.infos = [json.loads(s) for s in self.client.make(json.dumps(self.spec))]

    def reset(
        self,
        seeds: list[int | None],
        mask: np.ndarray | None = None,
        options: list[tuple[float | None, float | None]] | None = None,
    ) -> np.ndarray:
        if self.client.broken is not None:
            self.reconnect()
        return self.client.reset(seeds, mask, options)

    def state(self, i: int) -> dict[str, Any]:
        return json.loads(self.client.state_json(int(i)))

    def close(self) -> None:
        healthy = self.client.broken is None
        try:
            self.client.close(self.owned)
        finally:
            if self.launcher is not None:
                self.launcher.stop(graceful=healthy)


@dataclass(frozen=True)
class ShmOptions:
    """How a client waits for its servers, and how the servers it starts wait for actions
    (the keyword arguments of :class:`ShmVectorEnv` of the same names)."""

    wait: str = "hybrid"
    spin_us: float = 200.0
    timeout: float = 1.0
    step_timeout: float = 60.0
    connect_timeout: float = 10.0
    server_wait: str = "hybrid"
    server_spin_us: int = 100
    copy: bool = False


def _open(
    env: str | None,
    num_envs: int | None,
    *,
    workers: int,
    shards_per_worker: int,
    num_threads: int | None,
    mode: str,
    over: dict[str, Any],
    per_env: list[dict[str, Any]] | None,
    run_id: str | None,
    shards: list[int] | None,
    opts: ShmOptions,
) -> tuple[_ShmBatch, str]:
    launcher = None
    task = task_of(env) if env is not None else None
    if env is not None:  # the id's configuration version (AIFM/Heading-v1 -> version 1)
        over = versioned(env, over)
        if per_env is not None:
            per_env = [versioned(env, c) for c in per_env]
    if run_id is None:
        if num_envs is None:
            raise ConfigError("num_envs is required when the servers are started here")
        task = task or "heading"
        run_id = new_run_id()
        launcher = Launcher(
            run_id,
            plan_shards(num_envs, workers, shards_per_worker),
            env=task,
            config_json=to_json(over),
            autoreset=mode,
            threads=num_threads or 1,
            wait=opts.server_wait,
            spin_us=opts.server_spin_us,
        ).start()
    try:
        client = _core.ShmClient(
            run_id,
            shards,
            opts.wait,
            float(opts.spin_us),
            float(opts.timeout),
            float(opts.step_timeout),
            float(opts.connect_timeout),
            bool(opts.copy),
        )
        if num_envs is not None and client.num_envs != num_envs:
            client.close(False)
            raise ConfigError(
                f"run {run_id!r} serves {client.num_envs} envs (on the attached shards), "
                f"not num_envs = {num_envs}"
            )
        spec: dict[str, Any] = {"autoreset_mode": mode}
        if num_threads is not None:
            spec["num_threads"] = num_threads
        if task is not None:
            spec.update(task=task, config=over)
        if per_env is not None:
            spec["configs"] = per_env
        batch = _ShmBatch(client, spec, launcher, owned=launcher is not None)
    except BaseException:
        if launcher is not None:
            launcher.stop(timeout=1.0)
        raise
    return batch, run_id


class ShmVectorEnv(AifmVectorEnv):
    """A Gymnasium ``VectorEnv`` whose envs are stepped by ``aifm-server`` processes.

    Args:
        env: env id (``"AIFM/Heading-v0"``) or task name; None when attaching keeps the
            server's task and configuration.
        num_envs: number of envs (required when starting servers; checked when attaching).
        workers: server processes to start.
        shards_per_worker: shards (batches stepped together) per server process.
        num_threads: threads per shard (default: 1 for started servers; when attaching, the
            server's setting).
        autoreset_mode: ``NEXT_STEP`` (default), ``SAME_STEP`` or ``DISABLED``.
        render_mode: None or ``"rgb_array"``.
        configs: per-env configuration dicts (as for :class:`aifm.envs.vector.AifmVectorEnv`).
        run_id: attach to the running servers of this run instead of starting new ones.
        shards: with ``run_id``: attach only these shard indices (several learners can share
            a run, one per shard).
        copy: return observations as fresh arrays instead of shared-memory views.
        wait: ``"hybrid"`` (spin about one step, at most ``spin_us``, then block),
            ``"event"`` (block at once) or ``"poll"`` (spin; for pinned cores only).
        spin_us: longest spin before blocking [µs].
        timeout: a dead server raises :class:`ServerGone` within about this time [s].
        step_timeout: a living server that does not answer within this time raises
            :class:`ShmTimeout` [s].
        connect_timeout: time to wait for the servers' services to appear [s].
        server_wait, server_spin_us: waiting strategy of started servers.
        **kwargs: configuration of every env, as for :class:`aifm.AifmEnv`.
    """

    def __init__(
        self,
        env: str | None = None,
        num_envs: int | None = None,
        workers: int = 1,
        *,
        shards_per_worker: int = 1,
        num_threads: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        configs: list[dict[str, Any]] | None = None,
        run_id: str | None = None,
        shards: list[int] | None = None,
        copy: bool = False,
        wait: str = "hybrid",
        spin_us: float = 200.0,
        timeout: float = 1.0,
        step_timeout: float = 60.0,
        connect_timeout: float = 10.0,
        server_wait: str = "hybrid",
        server_spin_us: int = 100,
        **kwargs: Any,
    ) -> None:
        self.closed = True  # until fully open (gymnasium's __del__ checks it)
        autoreset_mode = resolve_modes(autoreset_mode, render_mode)
        over = build_overrides(**kwargs)
        per_env = None
        if configs is not None:
            if num_envs is not None and len(configs) != num_envs:
                raise ConfigError(f"configs has {len(configs)} entries, expected {num_envs}")
            per_env = [json.loads(to_json(build_overrides(**{**kwargs, **c}))) for c in configs]
        opts = ShmOptions(
            wait=wait,
            spin_us=spin_us,
            timeout=timeout,
            step_timeout=step_timeout,
            connect_timeout=connect_timeout,
            server_wait=server_wait,
            server_spin_us=server_spin_us,
            copy=copy,
        )
        self._batch, self._run_id = _open(
            env,
            num_envs,
            workers=workers,
            shards_per_worker=shards_per_worker,
            num_threads=num_threads,
            mode=MODE_NAMES[autoreset_mode],
            over=over,
            per_env=per_env,
            run_id=run_id,
            shards=shards,
            opts=opts,
        )
        self._adopt(self._batch.info, self._batch.num_envs, autoreset_mode, render_mode, kwargs)

    @property
    def run_id(self) -> str:
        """Run id of the servers."""
        return self._run_id

    @property
    def env_offset(self) -> int:
        """Global index (in the run) of this env's first env: ``reset(seed=s)`` gives env
        ``i`` the seed ``s + env_offset + i`` (0 unless attached to a subset of shards)."""
        return self._batch.env_offset

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """As :meth:`aifm.envs.vector.AifmVectorEnv.reset`; an int seed numbers the envs by their
        global index in the run."""
        off = self._batch.env_offset
        if off and isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0:
            seed = [int(seed) + off + i for i in range(self.num_envs)]
        return super().reset(seed=seed, options=options)

    @property
    def server_pids(self) -> list[int]:
        """Process ids of the servers this env started (empty when attached)."""
        return self._batch.launcher.pids if self._batch.launcher is not None else []

    @property
    def copy(self) -> bool:
        """Whether observations are returned as copies."""
        return bool(self._batch.client.copy_obs)

    @copy.setter
    def copy(self, value: bool) -> None:
        self._batch.client.copy_obs = bool(value)

    @property
    def client(self) -> Any:
        """The underlying :class:`aifm._core.ShmClient`."""
        return self._batch.client

    def close_extras(self, **kwargs: Any) -> None:
        self._renderer = None
        batch = getattr(self, "_batch", None)
        if batch is not None:
            batch.close()
