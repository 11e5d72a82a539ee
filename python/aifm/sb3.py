"""stable-baselines3 ``VecEnv`` over the native Rust batch.

``AifmVecEnv("AIFM/Heading-v0", n_envs=16)`` is a drop-in for ``make_vec_env(...)``: it works
under ``VecMonitor``, ``VecNormalize``, ``EvalCallback`` and ``evaluate_policy``. Autoreset is
SB3's: a finished env is reset within the same step and its last observation is in
``infos[i]["terminal_observation"]``, with ``infos[i]["TimeLimit.truncated"]`` set when the
episode ended by the time limit only. ``seed(s)`` seeds env ``i`` with ``s + i`` at the next
``reset()``; without a seed, an env's first reset seeds it from OS entropy (the seed drawn is
in ``np_random_seed`` / ``get_attr("np_random_seed")``). ``set_options`` reaches the next
``reset()`` of each env, ``set_attr`` is per index, as in ``DummyVecEnv``. Returned arrays are
fresh copies (SB3 keeps references to them).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from ._errors import ConfigError
from ._extras import require_extra

try:
    from stable_baselines3.common.vec_env.base_vec_env import (
        VecEnv,
        VecEnvIndices,
        VecEnvObs,
        VecEnvStepReturn,
    )
except ImportError:
    require_extra("sb3", "aifm.sb3")  # names the extra when stable-baselines3 is missing
    raise

from . import _core
from ._validate import check_int
from .config import build_overrides, to_json
from .envs.env import AifmEnv
from .envs.registry import ENV_IDS, env_id_of, task_of, versioned
from .envs.vector import (
    EnvAttrs,
    SeedBook,
    check_actions,
    check_num_envs,
    check_num_threads,
    check_reset_options,
    check_seeds,
)
from .viz.renderer import Renderer

__all__ = ["AifmVecEnv"]


class AifmVecEnv(VecEnv):
    """SB3 vectorised environment of ``n_envs`` aifm environments in one Rust batch.

    Args:
        env: an env id (``"AIFM/Heading-v0"``) or a task name.
        n_envs: number of environments, 1..=2**20 (numpy integers accepted).
        num_threads: worker threads, 0..=4 × ``os.cpu_count()``, capped at ``n_envs``; 0
            (default): one per 32 free-flight or 128 tethered envs, at most one per core.
        seed: if given (0..=2**64 - n_envs), env ``i`` is seeded with ``seed + i`` at the
            first reset.
        env_kwargs: configuration, as for :class:`aifm.AifmEnv`.
        render_mode: ``None`` or ``"rgb_array"``.

    Bad arguments raise :class:`aifm.ConfigError` here, not at the first reset. After
    :meth:`close`, ``reset`` and ``step`` raise :class:`aifm.ConfigError`.

    Deliberate differences from ``DummyVecEnv`` (the envs live in one Rust batch, not in
    Python): attributes of the envs themselves (spaces, ``config``, ...) are shared by the
    batch, so :meth:`set_attr` refuses them with :class:`aifm.ConfigError` (other names are
    kept per env); :meth:`env_is_wrapped` is False for every env (no per-env Gymnasium
    wrappers); :meth:`env_method` other than ``state``, ``get_wrapper_attr`` and
    ``set_wrapper_attr`` runs on a prototype env of the configuration.
    """

    #: the Rust batch (``_core.BatchEnv``), or a transport's batch with the same methods
    _batch: Any

    def __init__(
        self,
        env: str = "AIFM/Heading-v0",
        n_envs: int = 1,
        num_threads: int = 0,
        seed: int | None = None,
        env_kwargs: dict[str, Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        task = task_of(env)
        n_envs = check_num_envs(n_envs, "n_envs")
        num_threads = check_num_threads(num_threads, n_envs)
        check_seeds(seed, n_envs)  # bad seeds fail here, not at the first reset
        kwargs = versioned(env, dict(env_kwargs or {}), (env_kwargs or {}).get("config"))
        self._env_id = env_id_of(env)
        self._proto = AifmEnv(task, render_mode=render_mode, **kwargs)
        over = to_json(build_overrides(**kwargs))
        self._batch = _core.BatchEnv(task, n_envs, over, None, num_threads, "same_step")
        self._adopt(task, n_envs, render_mode, seed)

    def _adopt(self, task: str, n_envs: int, render_mode: str | None, seed: int | None) -> None:
        """The attributes of the VecEnv, from the prototype env ``_proto`` (also for the
        subclasses whose batch lives elsewhere: :mod:`aifm.shm`, :mod:`aifm.ray`)."""
        self.task = task
        self.render_mode = render_mode
        self._actions: np.ndarray | None = None
        self._terms = self._proto.reward_terms
        self._metrics = self._proto.metric_names
        self._renderer: Any = None
        self._closed = False
        self._seed_book = SeedBook(n_envs)
        self._env_attrs = EnvAttrs(n_envs)
        VecEnv.__init__(self, n_envs, self._proto.observation_space, self._proto.action_space)
        self.metadata = dict(self._proto.metadata)
        # the registered spec: SB3's VecMonitor writes its id into monitor.csv's header
        self.spec = gym.spec(getattr(self, "_env_id", ENV_IDS[task]))
        self._proto.spec = self.spec  # get_attr("spec") answers the same
        self.seed(seed)  # SB3's VecEnv keeps the seeds of the next reset in `_seeds`

    # ------------------------------------------------------------------- VecEnv interface
    def _check_open(self) -> None:
        if self._closed:
            raise ConfigError(f"this {type(self).__name__} is closed: make a new one")

    def reset(self) -> VecEnvObs:
        """Reset every env with the seeds of :meth:`seed` and the options of
        :meth:`set_options` (both for this reset only, as ``DummyVecEnv``); an env reset for
        the first time without a seed is seeded from OS entropy (see
        :attr:`np_random_seed`). ``reset_infos[i]`` holds env ``i``'s ``target_*``."""
        self._check_open()
        opts = [
            check_reset_options(o or None, f"options of env {i}")
            for i, o in enumerate(self._options)
        ]
        seeds = self._seed_book.resolve(list(self._seeds), None)
        per_env = None if all(o is None for o in opts) else [o or (None, None) for o in opts]
        obs = self._batch.reset(seeds, None, per_env)
        self._seed_book.commit(seeds, None)
        self._reset_seeds()
        self._reset_options()
        targets = self._batch.targets()
        self.reset_infos = [
            {k: float(v[i]) for k, v in targets.items()} for i in range(self.num_envs)
        ]
        return obs

    def set_options(self, options: list[dict[str, Any]] | dict[str, Any] | None = None) -> None:
        """Options of the next :meth:`reset` (one dict for all envs or one per env):
        ``target_heading`` and ``initial_heading`` [rad], as :meth:`aifm.AifmEnv.reset`.
        Checked here: a bad key or value raises :class:`aifm.ConfigError` and keeps the
        options set before."""
        n = self.num_envs
        rows = options if isinstance(options, list) else [options] * n
        if len(rows) != n:
            raise ConfigError(f"set_options got {len(rows)} dicts, expected n_envs = {n}")
        for i, o in enumerate(rows):
            check_reset_options(o, f"options of env {i}")
        super().set_options(options)

    @property
    def np_random_seed(self) -> tuple[int, ...]:
        """The seed of each env, as :attr:`aifm.vector.AifmVectorEnv.np_random_seed` (also
        ``get_attr("np_random_seed")``): ``seed(s)`` then ``reset()`` gives ``s + i``; an
        env first reset without a seed gets one drawn from OS entropy."""
        return self._seed_book.seeds

    def step_async(self, actions: np.ndarray) -> None:
        self._check_open()
        self._actions = check_actions(actions, self.num_envs)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise ConfigError("step_wait() called without step_async()")
        out = self._batch.step(self._actions)
        self._actions = None
        infos: list[dict[str, Any]] = []
        terms = out["terms"]
        done = out["done"]
        for i in range(self.num_envs):
            info: dict[str, Any] = {
                f"reward_{n}": float(terms[i, k]) for k, n in enumerate(self._terms)
            }
            info["diverged"] = bool(out["diverged"][i])
            if done[i]:
                info["terminal_observation"] = out["final_obs"][i]
                info["TimeLimit.truncated"] = bool(out["truncated"][i] and not out["terminated"][i])
                info["is_success"] = bool(out["is_success"][i])
                for k, n in enumerate(self._metrics):
                    info[n] = float(out["metrics"][i, k])
            infos.append(info)
        rewards = out["rewards"].astype(np.float32)
        return out["obs"], rewards, done.copy(), infos

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed env ``i`` with ``seed + i`` at the next ``reset()`` (None: continue the
        streams); ``seed`` in 0..=2**64 - n_envs."""
        self._seeds = check_seeds(seed, self.num_envs)
        return list(self._seeds)

    def close(self) -> None:
        """Release the renderer; afterwards ``reset`` and ``step`` raise (closing twice is
        fine)."""
        self._renderer = None
        self._closed = True

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self._renderer is None:
            self._renderer = Renderer(self.task)
        return [self._renderer.draw(self._batch.state(i), []) for i in range(self.num_envs)]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        return super().render(mode=mode or "rgb_array")

    # ------------------------------------------------------------- attributes and methods
    def _indices(self, indices: VecEnvIndices) -> list[int]:
        n = self.num_envs
        if indices is None:
            return list(range(n))
        idx = [indices] if isinstance(indices, (int, np.integer)) else list(indices)
        out = []
        for i in idx:
            k = check_int("env index", i, -n, n - 1)
            out.append(k % n)
        return out

    def _env_attr(self, name: str, i: int) -> Any:
        """A shared attribute of the envs (the prototype env's) or env ``i``'s seed."""
        if name == "np_random_seed":
            return self._seed_book.seeds[i]
        if name in ("np_random", "_np_random", "_np_random_seed"):
            raise AttributeError(f"{name!r} is not kept per env: use 'np_random_seed'")
        return getattr(self._proto, name)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attributes of the envs: the shared ones (spaces, spec, config, reward terms...,
        those of :class:`aifm.AifmEnv`), ``np_random_seed`` per env, and any set with
        :meth:`set_attr` (per env). Unknown names raise ``AttributeError``."""
        return list(self._env_attrs.values(attr_name, self._indices(indices), self._env_attr))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set ``attr_name`` to ``value`` on the envs ``indices`` (each env keeps its own, as
        in ``DummyVecEnv``). Attributes of the envs themselves (those of
        :class:`aifm.AifmEnv`: spaces, config, ...) are shared by the Rust batch and fixed
        when it is built: setting one raises :class:`aifm.ConfigError` naming it."""
        idx = self._indices(indices)
        self._env_attrs.set(attr_name, dict.fromkeys(idx, value), self._env_attr)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """``state`` returns each env's true state; ``get_wrapper_attr`` and
        ``set_wrapper_attr`` are :meth:`get_attr` and :meth:`set_attr` (per env); other
        methods run on a prototype env of the configuration."""
        idx = self._indices(indices)
        if method_name == "state":
            return [self._batch.state(i) for i in idx]
        if method_name == "get_wrapper_attr":
            return self.get_attr(method_args[0], idx)
        if method_name == "set_wrapper_attr":
            name, value = method_args
            self.set_attr(name, value, indices=idx)
            return [True for _ in idx]
        fn = getattr(self._proto, method_name)
        return [fn(*method_args, **method_kwargs) for _ in idx]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper[Any, Any, Any, Any]], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def state(self, i: int) -> dict[str, Any]:
        """The true state of env ``i`` in 0..n_envs-1 (see :meth:`aifm.AifmEnv.state`)."""
        return self._batch.state(check_int("env index i", i, 0, self.num_envs - 1))

    @property
    def num_threads(self) -> int:
        """Threads stepping the batch, as :attr:`aifm.envs.vector.AifmVectorEnv.num_threads`
        (``ShmVecEnv``: the total over the attached shards; ``RayVecEnv``: the first actor's,
        each actor's being capped at its number of envs)."""
        return int(self._batch.num_threads)

    @property
    def config(self) -> dict[str, Any]:
        """The resolved configuration of the envs."""
        return self._proto.config
