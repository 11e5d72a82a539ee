"""A vector env whose shards are stepped by Ray actors (:class:`RayVectorEnv`,
:class:`RayVecEnv`).

Layout: ``num_envs`` envs are split into ``num_actors`` contiguous shards (sizes differ by at
most one); actor ``k`` hosts shard ``k`` as one ``aifm._core.BatchEnv``. A step sends each
actor its rows of the action array (all actors step concurrently) and concatenates the
answers, so the result has exactly the layout, seeds and bits of
:class:`aifm.vector.AifmVectorEnv` with the same ``num_envs``.

Every action batch is validated on the driver before any actor moves (a bad batch changes no
state). Every returned array is a fresh copy.

Replacement of dead actors: the driver keeps each shard's history since its last full reset
with explicit seeds (that reset makes the past irrelevant) — the reset seeds and masks and
every action (8 bytes per env step). When an actor dies, a new one is started on the
cluster, replays the history (bit-identical, the simulator is deterministic) and the failed
call is repeated. A history longer than ``replay_limit`` env steps is dropped and a later
death raises :class:`ActorLost`.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import ray
from gymnasium.vector import AutoresetMode

from .._errors import ConfigError
from ..env import build_overrides, task_of, to_json
from ..vector import _MODES, AifmVectorEnv, describe, resolve_modes
from ._cluster import (
    ActorLost,
    actor_options,
    check_builds,
    check_fits,
    default_num_actors,
    get,
    init,
    is_actor_death,
    wait_started,
)
from .actors import BatchWorker

__all__ = ["RayVectorEnv", "plan"]

_ZERO_FILL = ("final_obs", "metrics")


def plan(num_envs: int, num_actors: int) -> list[int]:
    """Shard sizes: ``num_envs`` split into ``num_actors`` contiguous parts (the first ones
    one larger)."""
    q, r = divmod(num_envs, num_actors)
    return [q + (1 if k < r else 0) for k in range(num_actors)]


class _Shard:
    """Driver-side record of one actor: its handle, size, offset and replay history.

    The history is the log since the last full reset with explicit seeds: resets as entries,
    actions in one growing float32 array (8 bytes per env step)."""

    def __init__(self, actor: Any, n: int, offset: int) -> None:
        self.actor = actor
        self.n = n
        self.offset = offset
        self.log: list[tuple[Any, ...]] = []
        self.buf = np.empty((16, n, 2), dtype=np.float32)  # actions since the last entry
        self.t = 0
        self.logged = 0  # env steps in the history
        self.overflow = False  # history dropped: this shard cannot be replaced
        self.targets: dict[str, np.ndarray] | None = None  # since the last (auto)reset

    def _flush(self) -> None:
        if self.t:
            self.log.append(("steps", self.buf[: self.t].copy()))
            self.t = 0

    def history(self) -> list[tuple[Any, ...]]:
        self._flush()
        return list(self.log)

    def record_reset(self, seeds: list[int | None], mask: np.ndarray | None) -> None:
        full = mask is None or bool(np.all(mask))
        if full and all(s is not None for s in seeds):
            # the past no longer matters; stored unmasked (a batch's first reset must be)
            self.log, self.t, self.logged, self.overflow = [], 0, 0, False
            self.log.append(("reset", list(seeds), None))
            return
        self._flush()
        self.log.append(("reset", list(seeds), None if mask is None else mask.copy()))

    def record_step(self, actions: np.ndarray, limit: int) -> None:
        if self.overflow:
            return
        if self.t == len(self.buf):
            grown = np.empty((2 * len(self.buf), self.n, 2), dtype=np.float32)
            grown[: self.t] = self.buf
            self.buf = grown
        self.buf[self.t] = actions
        self.t += 1
        self.logged += self.n
        if self.logged > limit:
            self.log, self.t, self.overflow = [], 0, True
            self.buf = np.empty((16, self.n, 2), dtype=np.float32)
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
        num_cpus: float,
        options: dict[str, Any] | None,
        replay_limit: int,
        max_replacements: int,
        address: str | None,
        start_timeout: float = 120.0,
    ) -> None:
        init(address)
        if num_actors is None:
            num_actors = min(num_envs, default_num_actors(num_cpus))
        if not isinstance(num_actors, int) or not 1 <= num_actors <= num_envs:
            raise ConfigError(f"num_actors = {num_actors!r} must be an integer in 1..num_envs")
        check_fits(num_actors, num_cpus)
        self._args = (task, config_json, per_env, num_threads, mode)
        self._remote = ray.remote(BatchWorker).options(**actor_options(num_cpus, options))
        self.replay_limit = int(replay_limit)
        self.max_replacements = int(max_replacements)
        self.start_timeout = float(start_timeout)
        self.disabled = mode == "disabled"
        self.needs_reset = np.ones(num_envs, dtype=bool)  # driver-side view (DISABLED mode)
        self.replaced = 0
        self.shards: list[_Shard] = []
        offset = 0
        for n in plan(num_envs, num_actors):
            self.shards.append(_Shard(self._spawn(offset, n, None), n, offset))
            offset += n
        try:
            self.infos = wait_started([sh.actor.info.remote() for sh in self.shards], start_timeout)
            check_builds(self.infos)
        except BaseException:
            self.close()
            raise
        self.num_envs = num_envs
        self.obs_dim = int(self.infos[0]["obs_dim"])

    def _spawn(self, offset: int, n: int, log: list[tuple[Any, ...]] | None) -> Any:
        task, config_json, per_env, num_threads, mode = self._args
        mine = None if per_env is None else per_env[offset : offset + n]
        return self._remote.remote(task, n, config_json, mine, num_threads, mode, log)

    def _replace(self, k: int, error: BaseException) -> None:
        sh = self.shards[k]
        if sh.overflow:
            raise ActorLost(
                f"actor of shard {k} (envs {sh.offset}..{sh.offset + sh.n - 1}) died and its "
                f"history exceeds replay_limit = {self.replay_limit} env steps: {error}"
            ) from error
        if self.replaced >= self.max_replacements:
            raise ActorLost(
                f"actor of shard {k} died after {self.replaced} replacements "
                f"(max_replacements = {self.max_replacements}): {error}"
            ) from error
        with contextlib.suppress(Exception):  # already dead
            ray.kill(sh.actor, no_restart=True)
        sh.actor = self._spawn(sh.offset, sh.n, sh.history())
        self.replaced += 1
        try:  # placed, and the replay went through
            wait_started([sh.actor.info.remote()], self.start_timeout)
        except Exception as e:
            if not is_actor_death(e):
                raise
            raise ActorLost(
                f"the replacement actor of shard {k} failed while replaying its history: {e}"
            ) from e
        warnings.warn(
            f"aifm.ray: actor of shard {k} died ({type(error).__name__}); replaced by a new "
            f"actor that replayed {sh.logged} env steps",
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
        histories stay true)."""
        refs = [submit(k, sh.actor) for k, sh in enumerate(self.shards)]
        out: list[Any] = []
        failure: BaseException | None = None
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
        if failure is not None:
            raise failure
        return out

    def _answer(self, k: int, ref: Any, submit: Callable[[int, Any], Any]) -> Any:
        """The result of shard ``k``'s call ``ref``; a dead actor is replaced (its history
        replayed) and the call submitted again."""
        while True:
            try:
                return get(ref)
            except Exception as e:
                if not is_actor_death(e):
                    raise
                self._replace(k, e)
                ref = submit(k, self.shards[k].actor)

    # ------------------------------------------------------------- BatchEnv interface
    @property
    def num_threads(self) -> int:
        return int(self.infos[0]["num_threads"])

    def reset(self, seeds: list[int | None], mask: np.ndarray | None = None) -> np.ndarray:
        def part(sh: _Shard) -> tuple[list[int | None], np.ndarray | None]:
            m = None if mask is None else np.ascontiguousarray(mask[sh.offset : sh.offset + sh.n])
            return list(seeds[sh.offset : sh.offset + sh.n]), m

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
            from .._errors import ResetNeeded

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
        if not self.shards:
            raise ConfigError("this Ray vector env is closed (its actors are gone)")

    def state(self, i: int) -> dict[str, Any]:
        self._check_open()  # (the vector envs check the index)
        k = next(k for k, sh in enumerate(self.shards) if sh.offset <= i < sh.offset + sh.n)

        def submit(k: int, actor: Any) -> Any:
            return actor.state.remote(int(i) - self.shards[k].offset)

        return self._answer(k, submit(k, self.shards[k].actor), submit)

    def targets(self) -> dict[str, np.ndarray]:
        """The task targets of every env (as ``BatchEnv.targets``), from the last reset or
        autoreset of each shard (targets change only there)."""
        if any(sh.targets is None for sh in self.shards):
            return {}
        first = self.shards[0].targets
        return {k: np.concatenate([sh.targets[k] for sh in self.shards]) for k in first}

    def pids(self) -> list[int]:
        return [int(x["pid"]) for x in self._call(lambda k, a: a.info.remote())]

    def close(self) -> None:
        for sh in self.shards:
            with contextlib.suppress(Exception):  # already dead
                ray.kill(sh.actor, no_restart=True)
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


def _open(
    env: str,
    num_envs: int,
    num_actors: int | None,
    num_threads: int,
    mode: str,
    kwargs: dict[str, Any],
    configs: list[dict[str, Any]] | None,
    num_cpus: float,
    options: dict[str, Any] | None,
    replay_limit: int,
    max_replacements: int,
    address: str | None,
    start_timeout: float = 120.0,
) -> tuple[_RayBatch, dict[str, Any]]:
    from .. import _core

    task = task_of(env)
    if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
        raise ConfigError(f"num_envs = {num_envs!r} must be a positive integer")
    if not isinstance(num_threads, int) or num_threads < 1:
        raise ConfigError(f"num_threads = {num_threads!r} must be a positive integer (per actor)")
    if replay_limit < 0 or max_replacements < 0:
        raise ConfigError("replay_limit and max_replacements must be non-negative")
    over = to_json(build_overrides(**kwargs))
    per_env = None
    if configs is not None:
        if len(configs) != num_envs:
            raise ConfigError(f"configs has {len(configs)} entries, expected {num_envs}")
        per_env = [to_json(build_overrides(**{**kwargs, **c})) for c in configs]
        for j in sorted(set(per_env)):
            _core.Env(task, j)  # aifm's errors here, not an actor's death
    # the spaces and names come from a local probe (which also validates the configuration
    # here, with the usual errors, before any actor starts)
    info = describe(task, over)
    batch = _RayBatch(
        task, num_envs, num_actors, over, per_env, num_threads, mode, num_cpus, options,
        replay_limit, max_replacements, address, start_timeout,
    )  # fmt: skip
    return batch, info


class RayVectorEnv(AifmVectorEnv):
    """A Gymnasium ``VectorEnv`` of ``num_envs`` aifm envs hosted by Ray actors.

    Args:
        env: env id (``"AIFM/Heading-v0"``) or task name.
        num_envs: number of envs.
        num_actors: actors (shards); default one per ``num_cpus`` CPUs of the cluster, at
            most ``num_envs``.
        num_threads: threads of each actor's Rust batch.
        autoreset_mode: ``NEXT_STEP`` (default), ``SAME_STEP`` or ``DISABLED``.
        render_mode: None or ``"rgb_array"``.
        configs: per-env configuration dicts (as for :class:`aifm.vector.AifmVectorEnv`).
        num_cpus: CPUs reserved per actor (Ray resource).
        actor_options: more ``ray.remote`` options of the actors (``resources``,
            ``scheduling_strategy``, ``runtime_env``...).
        replay_limit: longest shard history [env steps] kept for replacing a dead actor.
        max_replacements: dead actors replaced over the env's life before
            :class:`ActorLost` is raised.
        address: Ray address to connect to if not connected (None: ``RAY_ADDRESS`` or a new
            local instance).
        start_timeout: longest wait for the actors to be placed and started [s].
        **kwargs: configuration of every env, as for :class:`aifm.AifmEnv`.

    Same observations, rewards, flags and infos as :class:`aifm.vector.AifmVectorEnv`;
    ``replaced`` counts replaced actors, ``actor_pids()`` lists the actors' process ids.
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
        **kwargs: Any,
    ) -> None:
        self.closed = True  # until fully open (gymnasium's __del__ checks it)
        autoreset_mode = resolve_modes(autoreset_mode, render_mode)
        self._batch, info = _open(
            env, num_envs, num_actors, num_threads, _MODES[autoreset_mode], kwargs, configs,
            num_cpus, actor_options, replay_limit, max_replacements, address, start_timeout,
        )  # fmt: skip
        self._adopt(info, num_envs, autoreset_mode, render_mode, kwargs)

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
        return self._batch.replaced

    def actor_pids(self) -> list[int]:
        """Process ids of the actors (on their nodes), in shard order."""
        return self._batch.pids()

    def close_extras(self, **kwargs: Any) -> None:
        self._renderer = None
        batch = getattr(self, "_batch", None)
        if batch is not None:
            batch.close()


_LAZY: dict[str, type] = {}


def _ray_vec_env() -> type:
    if "RayVecEnv" in _LAZY:
        return _LAZY["RayVecEnv"]

    from ..env import AifmEnv
    from ..sb3 import AifmVecEnv

    class RayVecEnv(AifmVecEnv):
        """SB3 ``VecEnv`` over Ray actors (the semantics of :class:`aifm.sb3.AifmVecEnv`).

        Args:
            env: env id or task name.
            n_envs: number of envs.
            num_actors, num_threads, num_cpus, actor_options, replay_limit,
                max_replacements, address, start_timeout: as for :class:`RayVectorEnv`.
            seed: env ``i`` is seeded with ``seed + i`` at the first reset.
            env_kwargs: configuration, as for :class:`aifm.AifmEnv`.
            render_mode: None or ``"rgb_array"``.
        """

        def __init__(
            self,
            env: str = "AIFM/Heading-v0",
            n_envs: int = 1,
            num_actors: int | None = None,
            num_threads: int = 1,
            seed: int | None = None,
            env_kwargs: dict[str, Any] | None = None,
            render_mode: str | None = None,
            *,
            num_cpus: float = 1.0,
            actor_options: dict[str, Any] | None = None,
            replay_limit: int = 10_000_000,
            max_replacements: int = 8,
            address: str | None = None,
            start_timeout: float = 120.0,
        ) -> None:
            kwargs = dict(env_kwargs or {})
            self._proto = AifmEnv(task_of(env), render_mode=render_mode, **kwargs)
            self._batch, info = _open(
                env, n_envs, num_actors, num_threads, "same_step", kwargs, None, num_cpus,
                actor_options, replay_limit, max_replacements, address, start_timeout,
            )  # fmt: skip
            self._adopt(info["task"], n_envs, render_mode, seed)

        @property
        def replaced(self) -> int:
            """Dead actors replaced so far."""
            return self._batch.replaced

        def actor_pids(self) -> list[int]:
            """Process ids of the actors, in shard order."""
            return self._batch.pids()

        def close(self) -> None:
            self._renderer = None
            self._batch.close()

    RayVecEnv.__module__ = "aifm.ray"
    _LAZY["RayVecEnv"] = RayVecEnv
    return RayVecEnv
