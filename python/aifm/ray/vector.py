"""A vector env whose shards are stepped by Ray actors (:class:`RayVectorEnv`,
:class:`RayVecEnv`).

Layout: ``num_envs`` envs are split into ``num_actors`` contiguous shards (sizes differ by at
most one); actor ``k`` hosts shard ``k`` as one ``aifm._core.BatchEnv``. A step sends each
actor its rows of the action array (all actors step concurrently) and concatenates the
answers, so the result has exactly the layout, seeds and bits of
:class:`aifm.envs.vector.AifmVectorEnv` with the same ``num_envs``.

Every action batch is validated on the driver before any actor moves (a bad batch changes no
state). Every returned array is a fresh copy.

Replacement of dead actors: the driver keeps each shard's history since its last full reset
with explicit seeds (that reset makes the past irrelevant) — the reset seeds and masks and
every action (8 bytes per env step). When an actor dies, a new one is started on the
cluster, replays the history (bit-identical, the simulator is deterministic) and the failed
call is repeated. A history longer than ``replay_limit`` env steps is dropped and a later
death raises :class:`ActorLost`; so are the histories of shards whose call was interrupted
(Ctrl-C while waiting for them: the driver cannot know whether they made it).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import ray
from gymnasium.vector import AutoresetMode

from .. import _core
from .._errors import ConfigError, ResetNeeded
from .._validate import check_int
from ..config import build_overrides, to_json
from ..envs.registry import task_of, versioned
from ..envs.shards import shard_sizes
from ..envs.vector import (
    MODE_NAMES,
    AifmVectorEnv,
    check_num_envs,
    describe,
    resolve_modes,
)
from .actors import BatchWorker
from .cluster import ActorLost, ActorPool, check_seconds, get, is_actor_death

__all__ = ["RayFacade", "RayVectorEnv", "open_batch"]

_ZERO_FILL = ("final_obs", "metrics")


class _Shard:
    """Driver-side record of one actor's shard: its size, offset and replay history.

    The history is the log since the last full reset with explicit seeds: resets as entries,
    actions in one growing float32 array (8 bytes per env step)."""

    def __init__(self, n: int, offset: int) -> None:
        self.n = n
        self.offset = offset
        self.log: list[tuple[Any, ...]] = []
        self.buf = np.empty((16, n, 2), dtype=np.float32)  # actions since the last entry
        self.t = 0
        self.logged = 0  # env steps in the history
        self.lost: str | None = None  # why the history was dropped: no replacement then
        self.targets: dict[str, np.ndarray] | None = None  # since the last (auto)reset

    def _flush(self) -> None:
        if self.t:
            self.log.append(("steps", self.buf[: self.t].copy()))
            self.t = 0

    def history(self) -> list[tuple[Any, ...]]:
        self._flush()
        return list(self.log)

    def drop(self, why: str) -> None:
        """Forget the history (``why``: for the error of a later death)."""
        self.log, self.t, self.lost = [], 0, why
        self.buf = np.empty((16, self.n, 2), dtype=np.float32)

    def record_reset(
        self,
        seeds: list[int | None],
        mask: np.ndarray | None,
        options: list[tuple[float | None, float | None]] | None = None,
    ) -> None:
        full = mask is None or bool(np.all(mask))
        opts = None if options is None else list(options)
        if full and all(s is not None for s in seeds):
            # the past no longer matters; stored unmasked (a batch's first reset must be)
            self.log, self.t, self.logged, self.lost = [], 0, 0, None
            self.log.append(("reset", list(seeds), None, opts))
            return
        if self.lost:
            return
        self._flush()
        self.log.append(("reset", list(seeds), None if mask is None else mask.copy(), opts))

    def record_step(self, actions: np.ndarray, limit: int) -> None:
        if self.lost:
            return
        if self.t == len(self.buf):
            grown = np.empty((2 * len(self.buf), self.n, 2), dtype=np.float32)
            grown[: self.t] = self.buf
            self.buf = grown
        self.buf[self.t] = actions
        self.t += 1
        self.logged += self.n
        if self.logged > limit:
            self.drop(f"its history passed replay_limit = {limit} env steps")
            warnings.warn(
                f"aifm.ray: the history of envs {self.offset}..{self.offset + self.n - 1} "
                f"passed replay_limit = {limit} env steps and was dropped: until the next "
                "reset with explicit seeds, a death of their actor raises ActorLost",
                RuntimeWarning,
                stacklevel=5,
            )


class _RayBatch:
    """The interface of ``aifm._core.BatchEnv`` over Ray actors, with replacement."""

    def __init__(
        self,
        task: str,
        num_envs: int,
        num_actors: int | None,
        config_json: str,
        per_env: list[str] | None,
        num_threads: int,
        mode: str,
        *,
        num_cpus: float,
        actor_options: dict[str, Any] | None,
        replay_limit: int,
        max_replacements: int,
        address: str | None,
        start_timeout: float,
        call_timeout: float | None,
    ) -> None:
        if num_actors is not None:
            num_actors = check_int("num_actors", num_actors, 1, num_envs)
        self.pool = ActorPool(
            BatchWorker, num_cpus, actor_options, max_replacements, start_timeout, address
        )
        if num_actors is None:
            num_actors = min(num_envs, self.pool.default_size())
        self._args = (task, config_json, per_env, num_threads, mode)
        self.replay_limit = replay_limit
        self.call_timeout = call_timeout
        self.disabled = mode == "disabled"
        self.needs_reset = np.ones(num_envs, dtype=bool)  # driver-side view (DISABLED mode)
        self.shards: list[_Shard] = []
        offset = 0
        for n in shard_sizes(num_envs, num_actors):
            self.shards.append(_Shard(n, offset))
            offset += n
        self.infos = self.pool.start([self._worker_args(sh, None) for sh in self.shards])
        self.num_envs = num_envs
        self.obs_dim = int(self.infos[0]["obs_dim"])

    def _worker_args(self, sh: _Shard, log: list[tuple[Any, ...]] | None) -> tuple[Any, ...]:
        """The :class:`BatchWorker` arguments of shard ``sh`` (threads capped at its size)."""
        task, config_json, per_env, num_threads, mode = self._args
        mine = None if per_env is None else per_env[sh.offset : sh.offset + sh.n]
        return task, sh.n, config_json, mine, min(num_threads, sh.n), mode, log

    def _replace(self, k: int, error: BaseException) -> None:
        sh = self.shards[k]
        if sh.lost:
            raise ActorLost(
                f"actor of shard {k} (envs {sh.offset}..{sh.offset + sh.n - 1}) died and "
                f"{sh.lost}: {error}"
            ) from error
        self.pool.replace(
            k,
            self._worker_args(sh, sh.history()),
            error,
            f"actor of shard {k}",
            f"replaying the history of shard {k}",
        )
        warnings.warn(
            f"aifm.ray: actor of shard {k} "
            f"{'hung' if isinstance(error, TimeoutError) else f'died ({type(error).__name__})'}; "
            f"replaced by a new actor that replayed {sh.logged} env steps",
            RuntimeWarning,
            stacklevel=4,
        )

    def _call(
        self,
        submit: Callable[[int, Any], Any],
        record: Callable[[int], None] | None = None,
    ) -> list[Any]:
        """``submit(k, actor)`` to every actor at once, collect in order; a dead actor is
        replaced and its call submitted again. ``record(k)`` follows each success, also when
        another shard raised (whose error is re-raised once every shard has answered, so the
        histories stay true). Interrupted (Ctrl-C), the shards not yet recorded may or may
        not have made the call: their histories are dropped (a later death is ActorLost, not
        a replay to another state)."""
        refs = [submit(k, a) for k, a in enumerate(self.pool.actors)]
        out: list[Any] = []
        failure: BaseException | None = None
        k = 0
        try:
            for k, ref in enumerate(refs):
                try:
                    out.append(self._answer(k, ref, submit))
                except ActorLost:
                    raise
                except Exception as e:
                    failure = failure or e
                    out.append(None)
                    continue
                if record is not None:
                    record(k)
        except BaseException as e:
            if record is not None and not isinstance(e, Exception):
                for sh in self.shards[k:]:
                    sh.drop("a call to it was interrupted (its state is unknown to the driver)")
            raise
        if failure is not None:
            raise failure
        return out

    def _answer(self, k: int, ref: Any, submit: Callable[[int, Any], Any]) -> Any:
        """The result of shard ``k``'s call ``ref``; a dead actor is replaced (its history
        replayed) and the call submitted again."""
        while True:
            error: BaseException
            try:
                return get(ref, timeout=self.call_timeout)  # None: wait for ever
            except ray.exceptions.GetTimeoutError:
                # alive but stuck (a wedged node, a deadlocked library): Ray reports no death,
                # so it is replaced like a dead one (as the evaluator does with a chunk)
                error = TimeoutError(
                    f"hung: shard {k} did not answer within call_timeout = {self.call_timeout:g} s"
                )
            except Exception as e:
                if not is_actor_death(e):
                    raise
                error = e
            self._replace(k, error)
            ref = submit(k, self.pool.actors[k])

    # ------------------------------------------------------------- BatchEnv interface
    @property
    def num_threads(self) -> int:
        return int(self.infos[0]["num_threads"])

    def reset(
        self,
        seeds: list[int | None],
        mask: np.ndarray | None = None,
        options: list[tuple[float | None, float | None]] | None = None,
    ) -> np.ndarray:
        def part(sh: _Shard) -> tuple[Any, ...]:
            sl = slice(sh.offset, sh.offset + sh.n)
            m = None if mask is None else np.ascontiguousarray(mask[sl])
            return list(seeds[sl]), m, None if options is None else list(options[sl])

        self._check_open()
        parts = [part(sh) for sh in self.shards]
        res = self._call(
            lambda k, a: a.reset.remote(*parts[k]),
            lambda k: self.shards[k].record_reset(*parts[k]),
        )
        for sh, (_, targets) in zip(self.shards, res, strict=True):
            sh.targets = targets
        self.needs_reset[slice(None) if mask is None else mask] = False
        return np.concatenate([obs for obs, _ in res])

    def step(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        self._check_open()
        if self.disabled and self.needs_reset.any():
            # checked here, before any actor moves, as the local batch checks every env first
            i = int(np.flatnonzero(self.needs_reset)[0])
            raise ResetNeeded(
                f"env {i} needs a reset (autoreset is disabled or reset() was never called)"
            )
        rows = [actions[sh.offset : sh.offset + sh.n] for sh in self.shards]
        res = self._call(
            lambda k, a: a.step.remote(rows[k]),
            lambda k: self.shards[k].record_step(rows[k], self.replay_limit),
        )
        for sh, r in zip(self.shards, res, strict=True):
            if "targets" in r:  # the shard autoreset envs: its targets came with the step
                sh.targets = r.pop("targets")
        out = _merge(res, [sh.n for sh in self.shards], self.obs_dim)
        if self.disabled:
            self.needs_reset |= out["done"]
        return out

    def _check_open(self) -> None:
        self.pool.check_usable("Ray vector env")

    def state(self, i: int) -> dict[str, Any]:
        self._check_open()  # (the vector envs check the index)
        k = next(k for k, sh in enumerate(self.shards) if sh.offset <= i < sh.offset + sh.n)

        def submit(k: int, actor: Any) -> Any:
            return actor.state.remote(int(i) - self.shards[k].offset)

        return self._answer(k, submit(k, self.pool.actors[k]), submit)

    def targets(self) -> dict[str, np.ndarray]:
        """The task targets of every env (as ``BatchEnv.targets``), from the last reset or
        autoreset of each shard (targets change only there)."""
        if any(sh.targets is None for sh in self.shards):
            return {}
        parts = [sh.targets for sh in self.shards if sh.targets is not None]
        return {k: np.concatenate([t[k] for t in parts]) for k in parts[0]}

    def pids(self) -> list[int]:
        self._check_open()
        return [int(x["pid"]) for x in self._call(lambda k, a: a.info.remote())]

    def close(self) -> None:
        self.pool.close()
        self.shards = []


def _merge(parts: list[dict[str, np.ndarray]], sizes: list[int], obs_dim: int) -> dict[str, Any]:
    """Concatenate the shards' step outputs; ``final_obs``/``metrics`` (present only in
    shards where an episode ended) are zero rows elsewhere."""
    if len(parts) == 1:
        return {k: np.array(v) for k, v in parts[0].items()}
    out: dict[str, Any] = {}
    keys = [k for k in parts[0] if k not in _ZERO_FILL]
    for key in keys:
        out[key] = np.concatenate([p[key] for p in parts])
    for key in _ZERO_FILL:
        have = [p[key] for p in parts if key in p]
        if not have:
            continue
        width = have[0].shape[1]
        out[key] = np.concatenate(
            [
                p[key] if key in p else np.zeros((n, width), dtype=have[0].dtype)
                for p, n in zip(parts, sizes, strict=True)
            ]
        )
    return out


def open_batch(
    env: str,
    num_envs: int,
    num_actors: int | None,
    num_threads: int,
    mode: str,
    kwargs: dict[str, Any],
    configs: list[dict[str, Any]] | None,
    ray_opts: dict[str, Any],
) -> tuple[_RayBatch, dict[str, Any]]:
    """Check the arguments (before Ray is joined or an actor starts), probe the
    configuration locally and start the actors. ``ray_opts``: the keyword-only options of
    :class:`RayVectorEnv`."""
    task = task_of(env)
    kwargs = versioned(env, kwargs, kwargs.get("config"))
    num_threads = check_int("num_threads (per actor)", num_threads, 1, 1024)
    replay_limit = check_int("replay_limit", ray_opts["replay_limit"], 0, 2**62)
    timeout = ray_opts["call_timeout"]
    if timeout is not None:
        ray_opts = {**ray_opts, "call_timeout": check_seconds("call_timeout", timeout)}
    over = to_json(build_overrides(**kwargs))
    per_env = None
    if configs is not None:
        if not isinstance(configs, (list, tuple)) or len(configs) != num_envs:
            raise ConfigError(f"configs must be a list of {num_envs} dicts, got {configs!r:.60}")
        per_env = [to_json(build_overrides(**{**kwargs, **c})) for c in configs]
        for j in sorted(set(per_env)):
            _core.Env(task, j)  # aifm's errors here, not an actor's death
    # the spaces and names come from a local probe (which also validates the configuration
    # here, with the usual errors, before any actor starts)
    info = describe(task, over)
    batch = _RayBatch(
        task,
        num_envs,
        num_actors,
        over,
        per_env,
        num_threads,
        mode,
        **{**ray_opts, "replay_limit": replay_limit},
    )
    return batch, info


class RayFacade:
    """What both Ray facades add to the local classes they extend (``_batch``: a
    :class:`_RayBatch`)."""

    _batch: _RayBatch

    @property
    def num_actors(self) -> int:
        """Number of actors (shards)."""
        return len(self._batch.shards)

    @property
    def shard_sizes(self) -> list[int]:
        """Envs per actor, in env order."""
        return [sh.n for sh in self._batch.shards]

    @property
    def replaced(self) -> int:
        """Dead actors replaced so far."""
        return self._batch.pool.replaced

    def actor_pids(self) -> list[int]:
        """Process ids of the actors (on their nodes), in shard order."""
        return self._batch.pids()

    def __getstate__(self) -> dict[str, Any]:
        raise TypeError(
            f"cannot pickle a {type(self).__name__}: its envs live in Ray actors owned by this "
            "process; make the env in the process that uses it (e.g. pass its arguments)"
        )


class RayVectorEnv(RayFacade, AifmVectorEnv):
    """A Gymnasium ``VectorEnv`` of ``num_envs`` aifm envs hosted by Ray actors.

    Args:
        env: env id (``"AIFM/Heading-v0"``) or task name.
        num_envs: number of envs, 1..=2**20 (numpy integers accepted).
        num_actors: actors (shards), 1..=``num_envs``; default one per ``num_cpus`` CPUs of
            the cluster, at most ``num_envs``.
        num_threads: threads of each actor's Rust batch, 1..=1024; capped at the actor's
            number of envs.
        autoreset_mode: ``NEXT_STEP`` (default), ``SAME_STEP`` or ``DISABLED``.
        render_mode: None or ``"rgb_array"``.
        configs: per-env configuration dicts (as for :class:`aifm.envs.vector.AifmVectorEnv`).
        num_cpus: CPUs reserved per actor (a Ray resource, not a thread limit; > 0).
        actor_options: more ``ray.remote`` options of the actors (``resources``,
            ``scheduling_strategy``, ``runtime_env``...).
        replay_limit: longest shard history [env steps] kept for replacing a dead actor.
        max_replacements: dead actors replaced over the env's life before
            :class:`ActorLost` is raised.
        address: Ray address to connect to if not connected (None: ``RAY_ADDRESS`` or a new
            local instance); ignored when this process is already connected.
        start_timeout: longest wait for the actors to be placed and started [s] (> 0).
        call_timeout: longest wait for an actor's answer to a call (step, reset, state) [s]
            (> 0), or None (default: wait for ever). An actor that overruns it is taken for
            hung: killed and replaced like a dead one (its history replayed, the same numbers),
            at most ``max_replacements`` times. Set it well above a step's normal time.
        **kwargs: configuration of every env, as for :class:`aifm.AifmEnv`.

    Same observations, rewards, flags and infos as :class:`aifm.envs.vector.AifmVectorEnv`;
    ``replaced`` counts replaced actors, ``actor_pids()`` lists the actors' process ids.
    Bad arguments raise :class:`aifm.ConfigError` before any actor starts. Not picklable
    (the actors belong to this process).
    """

    def __init__(
        self,
        env: str = "heading",
        num_envs: int = 1,
        num_actors: int | None = None,
        num_threads: int = 1,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        configs: list[dict[str, Any]] | None = None,
        *,
        num_cpus: float = 1.0,
        actor_options: dict[str, Any] | None = None,
        replay_limit: int = 10_000_000,
        max_replacements: int = 8,
        address: str | None = None,
        start_timeout: float = 120.0,
        call_timeout: float | None = None,
        **kwargs: Any,
    ) -> None:
        self.closed = True  # until fully open (gymnasium's __del__ checks it)
        autoreset_mode = resolve_modes(autoreset_mode, render_mode)
        num_envs = check_num_envs(num_envs)
        ray_opts = dict(
            num_cpus=num_cpus,
            actor_options=actor_options,
            address=address,
            replay_limit=replay_limit,
            max_replacements=max_replacements,
            start_timeout=start_timeout,
            call_timeout=call_timeout,
        )
        self._batch, info = open_batch(
            env,
            num_envs,
            num_actors,
            num_threads,
            MODE_NAMES[autoreset_mode],
            kwargs,
            configs,
            ray_opts,
        )
        self._adopt(info, num_envs, autoreset_mode, render_mode, kwargs)

    def close_extras(self, **kwargs: Any) -> None:
        self._renderer = None
        batch = getattr(self, "_batch", None)
        if batch is not None:
            batch.close()
