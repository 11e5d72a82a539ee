"""Native vector environment: N environments in one Rust batch, stepped on a thread pool.

``gymnasium.make_vec("AIFM/Heading-v0", num_envs=N)`` returns :class:`AifmVectorEnv` (the
registered ``vector_entry_point``). Seeds: ``reset(seed=s)`` gives env ``i`` the stream of
``s + i``; a list gives per-env seeds. Env ``i``'s results are bit-identical to a single
:class:`aifm.AifmEnv` reset with that seed and fed the same actions, whatever ``num_envs`` or
``num_threads``.

Buffer ownership: every array returned by :meth:`~AifmVectorEnv.reset` and
:meth:`~AifmVectorEnv.step` is a fresh copy owned by the caller; the Rust batch writes into its
own buffers with the GIL released and never touches returned arrays again (stable-baselines3
keeps references to observations).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import _core
from .._errors import (
    ActionError,
    ActionTypeError,
    ConfigError,
    ResetMaskError,
    ResetMaskTypeError,
)
from .._validate import SEED_MAX, check_action_values, check_int, check_real, draw_seed
from ..config import build_overrides, to_json
from ..viz.renderer import Renderer
from .registry import task_of, versioned

__all__ = [
    "MODE_NAMES",
    "RESET_OPTIONS",
    "AifmVectorEnv",
    "EnvAttrs",
    "SeedBook",
    "check_actions",
    "check_num_envs",
    "check_num_threads",
    "check_reset_mask",
    "check_reset_options",
    "check_seeds",
    "describe",
    "max_threads",
    "resolve_modes",
]

#: Largest batch the core builds.
MAX_ENVS = 1 << 20

#: The core's names of Gymnasium's autoreset modes.
MODE_NAMES = {
    AutoresetMode.NEXT_STEP: "next_step",
    AutoresetMode.SAME_STEP: "same_step",
    AutoresetMode.DISABLED: "disabled",
}


def max_threads() -> int:
    """The largest ``num_threads`` accepted: 4 × ``os.cpu_count()``, at most 1024 (more
    threads than that is a typo, not a configuration)."""
    return min(1024, 4 * (os.cpu_count() or 1))


def check_num_envs(num_envs: Any, name: str = "num_envs") -> int:
    """``num_envs`` as an int in 1..=2**20 (numpy integers accepted), else ConfigError."""
    return check_int(name, num_envs, 1, MAX_ENVS)


def check_num_threads(num_threads: Any, num_envs: int) -> int:
    """``num_threads`` checked (an integer in 0..=:func:`max_threads`) and capped at
    ``num_envs``: a thread beyond one per env would have nothing to step. 0 stays 0: the core
    then chooses one thread per 32 free-flight or 128 tethered envs (about 0.2 ms of stepping
    each; fewer envs per thread cost more in hand-offs than they save), at most one per
    core."""
    n = check_int("num_threads", num_threads, 0, max_threads())
    return min(n, num_envs)


def check_seeds(seed: Any, n: int) -> list[int | None]:
    """Per-env seeds of ``reset(seed=...)``: None, an int ``s`` (env ``i`` gets ``s + i``; all
    in 0..=2**64-1) or a list of ``n`` ints or Nones."""
    if seed is None:
        return [None] * n
    if isinstance(seed, (list, tuple)):
        if len(seed) != n:
            raise ConfigError(f"seed list has {len(seed)} entries, expected num_envs = {n}")
        return [
            None if s is None else check_int(f"seed[{i}]", s, 0, SEED_MAX)
            for i, s in enumerate(seed)
        ]
    s = check_int("seed", seed, 0, SEED_MAX - (n - 1))
    return [s + i for i in range(n)]


class SeedBook:
    """The seed of each env of a batch, as Gymnasium records them (``np_random_seed``).

    An env reset with a seed records it; an env whose first reset has no seed is seeded from
    OS entropy: one base ``s`` (:func:`aifm.env.draw_seed`, in 0..2**63) drawn per reset,
    env ``i`` getting ``s + i``, so ``reset(seed=s)`` (or the list :attr:`seeds`) replays
    them. Later resets without a seed (and autoresets) continue the envs' streams and keep
    the record. Read before the first reset, :attr:`seeds` draws the seeds that reset will
    use (as Gymnasium's ``np_random_seed`` does)."""

    def __init__(self, n: int) -> None:
        self._seeds: list[int | None] = [None] * n
        self._fresh = [True] * n  # never reset: an unseeded reset draws a seed

    @property
    def seeds(self) -> tuple[int, ...]:
        """The seed of every env (drawn now for envs never reset nor seeded)."""
        self._draw(range(len(self._seeds)))
        return tuple(int(s) for s in self._seeds)  # type: ignore[arg-type]

    def _draw(self, envs: Any) -> None:
        todo = [i for i in envs if self._seeds[i] is None]
        if todo:
            base = draw_seed()
            for i in todo:
                self._seeds[i] = base + i

    def resolve(self, seeds: list[int | None], mask: np.ndarray | None) -> list[int | None]:
        """The seeds to pass to the core for a reset of the envs in ``mask`` (all if None):
        given seeds as they are; None for an env never reset becomes its (drawn) seed."""
        envs = range(len(seeds)) if mask is None else np.flatnonzero(mask).tolist()
        self._draw([i for i in envs if seeds[i] is None and self._fresh[i]])
        out = list(seeds)
        for i in envs:
            if out[i] is None and self._fresh[i]:
                out[i] = self._seeds[i]
        return out

    def commit(self, seeds: list[int | None], mask: np.ndarray | None) -> None:
        """Record a reset that succeeded with the ``seeds`` of :meth:`resolve`."""
        envs = range(len(seeds)) if mask is None else np.flatnonzero(mask).tolist()
        for i in envs:
            if seeds[i] is not None:
                self._seeds[i] = seeds[i]
            self._fresh[i] = False


#: Attributes of the envs that the batch shares and fixes at construction: ``get_attr``
#: answers them for every env, ``set_attr`` refuses them.
_SHARED_ATTRS = frozenset(
    "task config trim obs_fields reward_terms metric_names render_mode metadata spec "
    "observation_space action_space np_random_seed np_random unwrapped".split()
)


class EnvAttrs:
    """Per-env attributes of a batch set through ``set_attr`` (SB3's and Gymnasium's
    contract: each env keeps its own value), over the shared ones of the batch."""

    def __init__(self, n: int) -> None:
        self._own: list[dict[str, Any]] = [{} for _ in range(n)]

    def values(self, name: str, envs: Any, shared: Callable[[str, int], Any]) -> tuple[Any, ...]:
        """The value of ``name`` for each env of ``envs``: its own if set, else
        ``shared(name, i)`` (which raises ``AttributeError`` for an unknown name)."""
        return tuple(self._own[i][name] if name in self._own[i] else shared(name, i) for i in envs)

    def set(self, name: str, values: dict[int, Any], shared: Callable[[str, int], Any]) -> None:
        """Set ``name`` to ``values[i]`` for each env ``i``; an attribute the batch shares
        (``shared`` answers it) is a :class:`ConfigError` and sets nothing."""
        if not isinstance(name, str):
            raise ConfigError(f"attribute name {name!r} must be a string")
        if name in _SHARED_ATTRS or not all(name in self._own[i] for i in values):
            try:
                shared(name, 0)
            except AttributeError:
                pass
            else:
                raise ConfigError(
                    f"{name!r} is shared by every env of the batch and fixed when it is built "
                    "(the Rust core's): it cannot be set per env; make a new vector env with "
                    "the value instead"
                )
        for i, v in values.items():
            self._own[i][name] = v


#: The reset options of the core (``AifmEnv.reset``), in the order the batch takes them.
RESET_OPTIONS = ("target_heading", "initial_heading")


def check_reset_options(options: Any, name: str = "options") -> tuple[float | None, ...] | None:
    """A dict of reset options (``target_heading``, ``initial_heading`` [rad]) as the tuple the
    core's batch takes, None for no options; else :class:`ConfigError` naming the key."""
    if options is None:
        return None
    if not isinstance(options, dict):
        raise ConfigError(f"{name} must be a dict or None, got {type(options).__name__}")
    unknown = set(options) - set(RESET_OPTIONS)
    if unknown:
        raise ConfigError(
            f"unknown reset option(s) {sorted(unknown)} in {name}: expected {sorted(RESET_OPTIONS)}"
        )
    if not options:
        return None
    return tuple(
        check_real(f"{name}[{k!r}]", options[k], "radians") if k in options else None
        for k in RESET_OPTIONS
    )


def check_reset_mask(mask: Any, n: int) -> np.ndarray:
    """Gymnasium's checks of ``options["reset_mask"]`` (same messages as
    ``SyncVectorEnv``): a numpy bool array of shape (n,) with a True entry."""
    key = "`options['reset_mask': mask]`"
    if not isinstance(mask, np.ndarray):
        raise ResetMaskTypeError(f"{key} must be a numpy array, got {type(mask)}")
    if mask.shape != (n,):
        raise ResetMaskError(f"{key} must have shape `({n},)`, got {mask.shape}")
    if mask.dtype != np.bool_:
        raise ResetMaskTypeError(f"{key} must have `dtype=np.bool_`, got {mask.dtype}")
    if not mask.any():
        raise ResetMaskError(f"{key} must contain a boolean array, got reset_mask={mask}")
    return mask.copy()


def check_actions(actions: Any, n: int) -> np.ndarray:
    """Validate a batch of actions: numeric, shape (n, 2), finite. Returns float32, C order.
    A scalar (``step(0)``) is an :class:`ActionTypeError` (a ``TypeError``, as in Gymnasium's
    vector envs)."""
    a = np.asarray(actions)
    if a.ndim == 0:
        raise ActionTypeError(
            f"actions must be an array of shape ({n}, 2), got {type(actions).__name__} {actions!r}"
        )
    if a.dtype.kind not in "fiu":
        raise ActionError(f"actions dtype {a.dtype} is not a real number type")
    if a.shape != (n, 2):
        raise ActionError(f"actions shape {a.shape} is not ({n}, 2)")
    check_action_values(a, lambda i: f"action of env {i[0]} (entry {i[1]})")
    return np.ascontiguousarray(a, dtype=np.float32)


def resolve_modes(autoreset_mode: AutoresetMode | str, render_mode: str | None) -> AutoresetMode:
    """Check ``render_mode`` and return ``autoreset_mode`` as an ``AutoresetMode`` (strings:
    Gymnasium's values or the core's names ``next_step``/``same_step``/``disabled``)."""
    if isinstance(autoreset_mode, str):
        by_name = {v: k for k, v in MODE_NAMES.items()}
        try:
            autoreset_mode = by_name.get(autoreset_mode) or AutoresetMode(autoreset_mode)
        except ValueError as e:
            raise ConfigError(f"autoreset_mode {autoreset_mode!r} is not valid") from e
    if render_mode not in (None, "rgb_array"):
        raise ConfigError(f"render_mode={render_mode!r}: expected None or 'rgb_array'")
    return autoreset_mode


def describe(task: str, config_json: str) -> dict[str, Any]:
    """What a vector env needs to know of its envs, from one probe env of the configuration
    (also validates it, with aifm's errors): task, observation fields, reward-term and metric
    names, resolved configuration and trim (None for the tethered task)."""
    probe = _core.Env(task, config_json)
    trim = probe.trim_json()
    return {
        "task": task,
        "obs_fields": probe.obs_fields(),
        "term_names": probe.term_names(),
        "metric_names": probe.metric_names(),
        "config": json.loads(probe.config_json()),
        "trim": json.loads(trim) if trim else None,
    }


class AifmVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """A batch of :class:`aifm.AifmEnv` of one task, in Rust.

    Args:
        task: a task name (``"tethered"``, ``"cruise"``, ``"heading"``) or an env id
            (``"AIFM/Heading-v0"``).
        num_envs: number of environments, 1..=2**20 (numpy integers accepted).
        num_threads: worker threads, 0..=4 × ``os.cpu_count()``, capped at ``num_envs`` (a
            thread per env is the most that can be busy); 0 (default): one per 32 free-flight
            or 128 tethered envs, at most one per core (see :func:`check_num_threads`).
            Results do not depend on it.
        autoreset_mode: Gymnasium's ``NEXT_STEP`` (default), ``SAME_STEP`` or ``DISABLED``.
        configs: optional list of per-env configuration dicts (same keys as the kwargs).
        **kwargs: configuration of every env, as for :class:`aifm.AifmEnv`.

    Infos follow ``gymnasium.vector.SyncVectorEnv`` over :class:`aifm.AifmEnv` (dicts of
    arrays with ``_key`` masks):

    * ``reset``: the task targets ``target_*`` (float64, absolute, see
      :meth:`aifm.AifmEnv.reset`) of the envs reset.
    * ``step``: ``reward_<term>`` and ``diverged`` for the envs that stepped; ``is_success``
      and the task metrics for envs whose episode ended; the ``target_*`` of the envs
      reset in this step (``NEXT_STEP``: the envs that finished at the previous step;
      ``SAME_STEP``: the envs that finished now, whose step info is in ``final_info``, with
      ``final_obs``, as in ``SyncVectorEnv``).

    Value arrays of keys absent for some envs hold zeros there (``SyncVectorEnv``'s
    convention); check the ``_key`` mask. Every transport gives the same infos, bit for bit:
    :class:`aifm.ray.RayVectorEnv` and :class:`aifm.shm.ShmVectorEnv` included.

    Seeds: an env's first reset without a seed seeds it from OS entropy, recorded in
    :attr:`np_random_seed` (per env, as ``SyncVectorEnv``'s); ``call``, ``get_attr`` and
    ``set_attr`` follow ``SyncVectorEnv`` (see each).

    Deliberate differences from ``SyncVectorEnv`` (the envs live in one Rust batch): the first
    reset must reset every env (a ``reset_mask`` with a False entry raises
    :class:`aifm.ResetNeeded`; an all-True one is a full reset); attributes that configure
    the batch cannot be set per env (:meth:`set_attr` raises :class:`aifm.ConfigError`).

    After :meth:`close`, ``reset`` and ``step`` raise :class:`aifm.ConfigError`.
    """

    #: the Rust batch (``_core.BatchEnv``), or a transport's batch with the same methods
    #: (:mod:`aifm.shm`, :mod:`aifm.ray`)
    _batch: Any
    _renderer: Renderer | None

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}

    def __init__(
        self,
        task: str = "heading",
        num_envs: int = 1,
        num_threads: int = 0,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        configs: list[dict[str, Any]] | None = None,
        **kwargs: Any,
    ) -> None:
        self.closed = True  # until fully open (gymnasium's __del__ checks it)
        kwargs = versioned(task, kwargs, kwargs.get("config"))
        task = task_of(task)
        autoreset_mode = resolve_modes(autoreset_mode, render_mode)
        num_envs = check_num_envs(num_envs)
        num_threads = check_num_threads(num_threads, num_envs)
        over = build_overrides(**kwargs)
        per_env = None
        if configs is not None:
            if not isinstance(configs, (list, tuple)):
                raise ConfigError(f"configs must be a list of dicts, got {type(configs).__name__}")
            if len(configs) != num_envs:
                raise ConfigError(f"configs has {len(configs)} entries, expected {num_envs}")
            per_env = [to_json(build_overrides(**{**kwargs, **c})) for c in configs]
        self._batch = _core.BatchEnv(
            task, num_envs, to_json(over), per_env, num_threads, MODE_NAMES[autoreset_mode]
        )
        self._adopt(describe(task, to_json(over)), num_envs, autoreset_mode, render_mode, kwargs)

    def _adopt(
        self,
        info: dict[str, Any],
        num_envs: int,
        autoreset_mode: AutoresetMode,
        render_mode: str | None,
        kwargs: dict[str, Any],
    ) -> None:
        """Set the attributes from a batch's description (:func:`describe`; the shm servers
        send the same keys): ``task``, ``obs_fields``, ``term_names``, ``metric_names``,
        ``config``, ``trim``."""
        fields = info["obs_fields"]
        self._kwargs = dict(kwargs)
        self.obs_fields = fields
        self.task = info["task"]
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, autoreset_mode=autoreset_mode)
        self.reward_terms = list(info["term_names"])
        self.metric_names = list(info["metric_names"])
        self.config = info["config"]
        self.trim = info["trim"]
        low = np.array([f["low"] for f in fields], dtype=np.float32)
        high = np.array([f["high"] for f in fields], dtype=np.float32)
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._mode = autoreset_mode
        self._seed_book = SeedBook(num_envs)
        self._env_attrs = EnvAttrs(num_envs)
        self._renderer = None
        self.closed = False

    @property
    def num_threads(self) -> int:
        """Threads stepping the batch: the ``num_threads`` asked for, at most ``num_envs``; for
        0 the count the core chose (one per 32 free-flight or 128 tethered envs, at most one
        per core). ``ShmVectorEnv``: the total over the attached shards; ``RayVectorEnv``: the
        first actor's."""
        return self._batch.num_threads

    def _check_open(self) -> None:
        if self.closed:
            raise ConfigError(f"this {type(self).__name__} is closed: make a new one")

    def _target_info(self, infos: dict[str, Any], envs: np.ndarray) -> None:
        """Add the ``target_*`` of the envs in the bool mask ``envs`` (SyncVectorEnv layout)."""
        if not envs.any():
            return
        for key, values in self._batch.targets().items():
            infos[key] = np.where(envs, values, 0.0)
            infos[f"_{key}"] = envs.copy()

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all envs, or those in ``options["reset_mask"]`` (numpy bool array of shape
        (N,) with a True entry, checked as ``SyncVectorEnv`` does: a wrong type or dtype is a
        :class:`aifm.ResetMaskTypeError`, a wrong shape or no True entry a
        :class:`aifm.ResetMaskError`). ``seed``: None, an int ``s`` (env ``i`` gets ``s + i``)
        or a list of N ints/Nones, all in 0..=2**64-1; an env reset for the first time
        without a seed is seeded from OS entropy (the seed drawn is in
        :attr:`np_random_seed`). Other options (``target_heading``, ``initial_heading``
        [rad], as :meth:`aifm.AifmEnv.reset`) apply to every env reset. Returns the
        observations (N, obs_dim) and the reset infos (the ``target_*`` of the envs reset).

        Deliberate difference: the first reset must reset every env (a mask with a False
        entry raises :class:`aifm.ResetNeeded`; an all-True mask is a full reset)."""
        self._check_open()
        seeds = check_seeds(seed, self.num_envs)
        if options is not None and not isinstance(options, dict):
            raise ConfigError(f"options must be a dict or None, got {type(options).__name__}")
        opts = dict(options or {})
        mask = None
        if "reset_mask" in opts:
            mask = check_reset_mask(opts.pop("reset_mask"), self.num_envs)
        one = check_reset_options(opts)
        if mask is not None and mask.all():
            mask = None  # every env: a full reset (also the first one)
        seeds = self._seed_book.resolve(seeds, mask)
        per_env = None if one is None else [one] * self.num_envs
        obs = self._batch.reset(seeds, mask, per_env)
        self._seed_book.commit(seeds, mask)
        infos: dict[str, Any] = {}
        self._target_info(infos, np.ones(self.num_envs, dtype=bool) if mask is None else mask)
        return obs, infos

    @property
    def np_random_seed(self) -> tuple[int, ...]:  # type: ignore[override]  # per env, as Sync
        """The seed of each env (``SyncVectorEnv``'s ``np_random_seed``): the last seed it was
        reset with, or the one drawn from OS entropy for an env first reset without a seed
        (read before the first reset: the seeds that reset will draw). Autoresets continue
        the streams and keep the seeds. ``reset(seed=list(env.np_random_seed))`` replays."""
        return self._seed_book.seeds

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        self._check_open()
        a = check_actions(actions, self.num_envs)
        out = self._batch.step(a)
        stepped = ~out["was_reset"]
        done = out["done"]
        infos: dict[str, Any] = {}
        if self._mode == AutoresetMode.SAME_STEP:
            # as SyncVectorEnv: a finished env's step info goes to final_info only, and a key
            # is present only if some env has it
            keep = ~done
            if keep.any():
                self._step_info(infos, out, keep, np.zeros_like(done))
            if done.any():
                final_obs = np.full(self.num_envs, None, dtype=object)
                for i in np.flatnonzero(done):
                    final_obs[i] = out["final_obs"][i]
                infos["final_obs"] = final_obs
                infos["_final_obs"] = done.copy()
                infos["final_info"] = self._step_info({}, out, done, done)
                infos["_final_info"] = done.copy()
                self._target_info(infos, done)  # the envs reset within this step
        else:
            if stepped.any():
                self._step_info(infos, out, stepped, done)
            if self._mode == AutoresetMode.NEXT_STEP and not stepped.all():
                self._target_info(infos, ~stepped)
        return out["obs"], out["rewards"], out["terminated"], out["truncated"], infos

    def _step_info(
        self, infos: dict[str, Any], out: dict[str, Any], envs: np.ndarray, ended: np.ndarray
    ) -> dict[str, Any]:
        """Add the step infos of the envs in ``envs`` (bool mask) to ``infos``, with the
        episode-end entries of those in ``ended``; values of the other envs are zeros
        (``SyncVectorEnv``'s layout)."""

        def put(key: str, values: np.ndarray, mask: np.ndarray) -> None:
            infos[key] = np.where(mask, values, np.zeros((), dtype=values.dtype))
            infos[f"_{key}"] = mask.copy()

        for k, name in enumerate(self.reward_terms):
            put(f"reward_{name}", out["terms"][:, k], envs)
        put("diverged", out["diverged"], envs)
        ended = ended & envs
        if ended.any():
            put("is_success", out["is_success"], ended)
            for k, name in enumerate(self.metric_names):
                put(name, out["metrics"][:, k], ended)
        return infos

    # -------------------------------------------- SyncVectorEnv's call / get_attr / set_attr
    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """``SyncVectorEnv.call``: the method ``name`` of each env called with the arguments
        (or the attribute's values, for an attribute). Methods: ``state`` (each env's true
        state), ``render`` (each env's frame; needs ``render_mode="rgb_array"``),
        ``get_wrapper_attr`` / ``set_wrapper_attr``; attributes: see :meth:`get_attr`."""
        self._check_open()
        if name == "state":
            return tuple(self.state(i) for i in range(self.num_envs))
        if name == "render":
            frames = self.render()
            return (None,) * self.num_envs if frames is None else tuple(frames)
        if name == "get_wrapper_attr":
            return self.get_attr(*args, **kwargs)
        if name == "set_wrapper_attr":
            attr, value = args
            self.set_attr(attr, [value] * self.num_envs)
            return (True,) * self.num_envs
        return self._env_attrs.values(name, range(self.num_envs), self._env_attr)

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """``SyncVectorEnv.get_attr``: the attribute ``name`` of each env. The envs'
        description is shared by the batch (``observation_space`` and ``action_space``, the
        single spaces; ``task``, ``config``, ``trim``, ``obs_fields``, ``reward_terms``,
        ``metric_names``, ``render_mode``, ``metadata``, ``spec``);
        ``np_random_seed`` is per env, and so is any attribute set with :meth:`set_attr`.
        An attribute the envs do not have is an ``AttributeError``."""
        return self.call(name)

    def set_attr(self, name: str, values: list[Any] | tuple[Any, ...] | Any) -> None:
        """``SyncVectorEnv.set_attr``: set the attribute ``name`` of each env (a list or
        tuple: one value per env; else the same value for all), read back by
        :meth:`get_attr`. Attributes that configure the Rust batch (those
        :meth:`get_attr` lists as shared, and ``np_random_seed``) cannot differ per env nor
        change after construction: setting one raises :class:`aifm.ConfigError` naming it
        (make a new env, or reset with a seed)."""
        self._check_open()
        if not isinstance(values, (list, tuple)):
            values = [values for _ in range(self.num_envs)]
        if len(values) != self.num_envs:
            raise ValueError(
                "Values must be a list or tuple with length equal to the number of environments. "
                f"Got `{len(values)}` values for {self.num_envs} environments."
            )
        self._env_attrs.set(name, dict(enumerate(values)), self._env_attr)

    def _env_attr(self, name: str, i: int) -> Any:
        """The value of a shared or per-env attribute of env ``i`` (AttributeError if none)."""
        if name == "np_random_seed":
            return self._seed_book.seeds[i]
        if name == "observation_space":
            return self.single_observation_space
        if name == "action_space":
            return self.single_action_space
        if name in _SHARED_ATTRS:
            return getattr(self, name)
        raise AttributeError(f"the envs of {type(self).__name__} have no attribute {name!r}")

    def state(self, i: int) -> dict[str, Any]:
        """The true state of env ``i`` in 0..num_envs-1 (see :meth:`aifm.AifmEnv.state`)."""
        return self._batch.state(check_int("env index i", i, 0, self.num_envs - 1))

    def render(self) -> tuple[np.ndarray, ...] | None:  # type: ignore[override, unused-ignore]  # RenderFrame
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode='rgb_array'")
            return None
        if self._renderer is None:
            self._renderer = Renderer(self.task)
        return tuple(self._renderer.draw(self.state(i), []) for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        self._renderer = None
