"""Distributed evaluation: the episodes of :func:`aifm.evaluation.episodes.run_episodes` spread over
Ray actors in chunks of seeds.

An episode depends only on its seed and the controller: the envs of a batch are independent
bit for bit, the PID baselines are per episode, and a policy is evaluated in fixed blocks of
rows on one thread (:meth:`aifm.evaluation.controllers.PolicyController.act`). So each chunk
can run on any actor, in any order, and the episodes — returned in seed order — equal the local
evaluation's bit for bit, whatever the number of actors or the chunk size.

Controllers travel as :class:`ControllerRecipe`: ``"pid"``, or the bytes of a run's files
(configuration, model, normalisation statistics), so the actors need no shared file system.
An actor that dies is replaced and its chunk run again (same numbers).
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import ray

from .._errors import ConfigError
from .._validate import check_int
from ..envs.registry import env_id_of
from ..evaluation.controllers import BASELINE_NAMES, BaselineController, make_controller
from ..evaluation.episodes import Episode, check_eval_seeds, progress_reporter
from ..runs import is_rllib_run, read_yaml, rllib_run_files, run_files
from .actors import EvalWorker
from .cluster import ActorPool, check_seconds, get, is_actor_death

__all__ = ["ControllerRecipe", "DistributedEvaluator", "pack_controller", "run_episodes"]


@dataclass(frozen=True)
class ControllerRecipe:
    """Everything an actor needs to build a controller.

    ``kind`` is ``"pid"`` (the task's baseline for ``env_id`` with ``env_kwargs``) or
    ``"run"`` (``files``: name → bytes of a run's ``config.yml``, model and normalisation
    statistics; ``model`` names the model file). ``key`` identifies the content."""

    kind: str
    name: str
    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    files: dict[str, bytes] = field(default_factory=dict)
    model: str = ""
    key: str = ""

    def build(self) -> Any:
        """The controller (on the actor)."""
        if self.kind == "pid":
            return BaselineController(self.env_id, self.env_kwargs)
        with tempfile.TemporaryDirectory(prefix="aifm-run-") as tmp:
            folder = Path(tmp)
            for name, data in self.files.items():
                (folder / name).parent.mkdir(parents=True, exist_ok=True)
                (folder / name).write_bytes(data)
            # an absolute model path: a bare name would be looked up in the worker's cwd first
            model = str(folder / self.model) if self.model else "best"
            ctl, *_ = make_controller(folder, self.env_id, None, model=model)
        return ctl  # everything is loaded: the files may go


def pack_controller(
    spec: str | Path | ControllerRecipe,
    env_id: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
    model: str = "best",
) -> ControllerRecipe:
    """A recipe from ``"pid"`` (needs ``env_id``) or a run folder (``model`` as for
    :func:`aifm.evaluation.controllers.load_run`)."""
    if isinstance(spec, ControllerRecipe):
        return spec
    if not isinstance(spec, (str, Path)):
        raise ConfigError(
            f"controller must be 'pid', a run folder or a ControllerRecipe, not a "
            f"{type(spec).__name__}: controllers travel to the actors as recipes (pass the run "
            "folder, or 'pid' with the env id)"
        )
    s = str(spec)
    kw = dict(env_kwargs or {})
    if s.lower() in BASELINE_NAMES:
        if env_id is None:
            raise ConfigError("the pid controller needs an env id (e.g. AIFM/Heading-v0)")
        key = hashlib.sha256(repr(("pid", env_id, sorted(kw.items()))).encode()).hexdigest()
        return ControllerRecipe("pid", "pid", env_id, kw, key=key)
    if is_rllib_run(s):
        files = {str(f): (Path(s) / f).read_bytes() for f in rllib_run_files(s)}
        cfg = read_yaml(Path(s) / "config.yml")
        cfg["algo"], model_name = "rllib_ppo", ""
    else:
        cfg, model_path, norm_path = run_files(s, model)
        files = {"config.yml": (Path(s) / "config.yml").read_bytes()}
        files[model_path.name] = model_path.read_bytes()
        if norm_path is not None:
            files[norm_path.name] = norm_path.read_bytes()
        model_name = model_path.name
    if env_id is not None and not _same_env(cfg["env_id"], env_id):
        raise ConfigError(f"run {s} was trained on {cfg['env_id']}, not {env_id}")  # as locally
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(name.encode() + b"\0" + files[name])
    return ControllerRecipe(
        "run", str(cfg["algo"]), str(cfg["env_id"]), kw, files, model_name, h.hexdigest()
    )


def _same_env(a: str, b: str) -> bool:
    """Whether two env ids or task names name the same env."""
    return env_id_of(a) == env_id_of(b)


class DistributedEvaluator:
    """A pool of evaluation actors.

    Args:
        num_actors: actors (default: one per ``num_cpus`` CPUs of the cluster).
        num_threads: env-stepping threads per actor.
        num_cpus: CPUs reserved per actor.
        actor_options: more ``ray.remote`` options (``resources``, ``runtime_env``...).
        max_replacements: dead actors replaced over the pool's life before
            :class:`ActorLost` is raised.
        address: Ray address if not connected (None: ``RAY_ADDRESS`` or a local instance).
        start_timeout: longest wait for the actors to be placed and started [s].
        torch_threads: threads of the policies' forward passes in the actors.
        chunk_timeout: longest time an actor may take over one chunk of episodes [s]
            (None: no limit). An actor that overruns it is taken for hung (a wedged node, a
            deadlocked library): it is killed and replaced, and its chunk runs again, as for
            an actor that died. Set it well above a chunk's normal time.

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(
        self,
        num_actors: int | None = None,
        num_threads: int = 1,
        num_cpus: float = 1.0,
        actor_options: dict[str, Any] | None = None,
        max_replacements: int = 8,
        address: str | None = None,
        start_timeout: float = 120.0,
        torch_threads: int = 1,
        chunk_timeout: float | None = None,
    ) -> None:
        if num_actors is not None:
            num_actors = check_int("num_actors", num_actors, 1, 1 << 20)
        num_threads = check_int("num_threads", num_threads, 1, 1024)
        torch_threads = check_int("torch_threads", torch_threads, 0, 1024)
        self.chunk_timeout = (
            None if chunk_timeout is None else check_seconds("chunk_timeout", chunk_timeout)
        )
        self.pool = ActorPool(
            EvalWorker, num_cpus, actor_options, max_replacements, start_timeout, address
        )
        self._worker_args = (num_threads, torch_threads)
        n = num_actors or self.pool.default_size()
        self.pool.start([self._worker_args] * n)

    @property
    def actors(self) -> list[Any]:
        """The actor handles (empty once closed)."""
        return self.pool.actors

    @property
    def num_actors(self) -> int:
        return len(self.pool.actors)

    @property
    def replaced(self) -> int:
        """Dead (or hung) actors replaced so far."""
        return self.pool.replaced

    def _check_open(self) -> None:
        self.pool.check_usable("DistributedEvaluator")

    def actor_pids(self) -> list[int]:
        """Process ids of the actors (on their nodes)."""
        self._check_open()
        return [int(get(a.info.remote())["pid"]) for a in self.actors]

    def _replace(self, k: int, error: BaseException) -> None:
        self.pool.replace(k, self._worker_args, error, f"evaluation actor {k}")

    def run(
        self,
        controller: str | Path | ControllerRecipe,
        env_id: str,
        seeds: Sequence[int],
        env_kwargs: dict[str, Any] | None = None,
        chunk: int | None = None,
        record: Sequence[int] = (),
        model: str = "best",
        progress: bool | Callable[[int, int], None] = False,
    ) -> list[Episode]:
        """One episode per seed (in seed order), as :func:`aifm.evaluation.episodes.run_episodes`.

        ``chunk`` seeds go to an actor at a time (default: about two chunks per actor, at
        most 128); ``progress`` shows a bar (True) or is called with (episodes done,
        total)."""
        self._check_open()
        seeds = check_eval_seeds(seeds)
        if chunk is None:
            chunk = max(1, min(128, math.ceil(len(seeds) / (2 * self.num_actors))))
        chunk = check_int("chunk", chunk, 1, 1 << 20)
        recipe = pack_controller(controller, env_id, env_kwargs, model)
        if not _same_env(recipe.env_id, env_id):  # (a run folder's is checked when packed)
            raise ConfigError(f"the {recipe.name} controller is for {recipe.env_id}, not {env_id}")
        rref = ray.put(recipe)
        kw = dict(env_kwargs or {})
        starts = list(range(0, len(seeds), chunk))
        rec = set(record)
        results: list[list[Episode] | None] = [None] * len(starts)
        todo = list(reversed(range(len(starts))))
        inflight: dict[Any, tuple[int, int, float]] = {}  # ref -> (chunk, actor, deadline)
        limit = self.chunk_timeout

        def submit(c: int, k: int) -> None:
            s0 = starts[c]
            part = seeds[s0 : s0 + chunk]
            local = [i - s0 for i in rec if s0 <= i < s0 + len(part)]
            ref = self.actors[k].run.remote(rref, env_id, part, kw, local)
            inflight[ref] = (c, k, math.inf if limit is None else time.monotonic() + limit)

        bar, report = progress_reporter(progress, len(seeds), "evaluating on Ray")
        done = 0
        try:
            for k in range(min(self.num_actors, len(starts))):
                submit(todo.pop(), k)
            while inflight:
                first = min(inflight, key=lambda r: inflight[r][2])  # earliest deadline
                left = inflight[first][2] - time.monotonic()
                wait = None if math.isinf(left) else max(0.0, left)
                ready, _ = ray.wait(list(inflight), num_returns=1, timeout=wait)
                if not ready:  # the earliest deadline passed: that actor is hung
                    c, k, _ = inflight.pop(first)  # it is killed, and the chunk run again
                    self._replace(k, TimeoutError(f"hung: chunk {c} ran past {limit} s"))
                    submit(c, k)
                    continue
                ref = ready[0]
                c, k, _ = inflight.pop(ref)
                try:
                    eps = get(ref)
                except Exception as e:
                    if not is_actor_death(e):
                        raise
                    self._replace(k, e)
                    submit(c, k)
                    continue
                results[c] = eps
                done += len(eps)
                report(done)
                if todo:
                    submit(todo.pop(), k)
        finally:
            if bar is not None:
                bar.close()
            for ref in inflight:
                with contextlib.suppress(Exception):
                    ray.cancel(ref)
        return [e for part in results if part is not None for e in part]

    def close(self) -> None:
        """Kill the actors (closing twice is fine); afterwards :meth:`run` raises."""
        self.pool.close()

    def __enter__(self) -> DistributedEvaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def run_episodes(
    controller: str | Path | ControllerRecipe,
    env_id: str,
    seeds: Sequence[int],
    env_kwargs: dict[str, Any] | None = None,
    num_actors: int | None = None,
    chunk: int | None = None,
    record: Sequence[int] = (),
    model: str = "best",
    progress: bool | Callable[[int, int], None] = False,
    address: str | None = None,
    chunk_timeout: float | None = None,
) -> list[Episode]:
    """:func:`aifm.evaluation.episodes.run_episodes` on Ray (a pool made for this call):
    ``controller`` is ``"pid"``, a run folder or a :class:`ControllerRecipe`. Same episodes,
    bit for bit; ``chunk_timeout`` [s] as in :class:`DistributedEvaluator`."""
    seeds = check_eval_seeds(seeds)  # these errors before any actor starts
    recipe = pack_controller(controller, env_id, env_kwargs, model)
    with DistributedEvaluator(num_actors, address=address, chunk_timeout=chunk_timeout) as pool:
        return pool.run(recipe, env_id, seeds, env_kwargs, chunk, record, model, progress)
