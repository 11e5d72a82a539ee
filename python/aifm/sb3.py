"""stable-baselines3 ``VecEnv`` over the native Rust batch.

``AifmVecEnv("AIFM/Heading-v0", n_envs=16)`` is a drop-in for ``make_vec_env(...)``: it works
under ``VecMonitor``, ``VecNormalize``, ``EvalCallback`` and ``evaluate_policy``. Autoreset is
SB3's: a finished env is reset within the same step and its last observation is in
``infos[i]["terminal_observation"]``, with ``infos[i]["TimeLimit.truncated"]`` set when the
episode ended by the time limit only. ``seed(s)`` seeds env ``i`` with ``s + i`` at the next
``reset()``. Returned arrays are fresh copies (SB3 keeps references to them).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from . import _core
from ._errors import ConfigError
from ._validate import check_int
from .config import build_overrides, to_json
from .envs.env import AifmEnv
from .envs.registry import ENV_IDS, task_of
from .envs.vector import check_actions, check_num_envs, check_num_threads, check_seeds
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
    """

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
        kwargs = dict(env_kwargs or {})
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
        VecEnv.__init__(self, n_envs, self._proto.observation_space, self._proto.action_space)
        self.metadata = dict(self._proto.metadata)
        # the registered spec: SB3's VecMonitor writes its id into monitor.csv's header
        self.spec = gym.spec(ENV_IDS[task])
        self._proto.spec = self.spec  # get_attr("spec") answers the same
        self.seed(seed)  # SB3's VecEnv keeps the seeds of the next reset in `_seeds`

    # ------------------------------------------------------------------- VecEnv interface
    def _check_open(self) -> None:
        if self._closed:
            raise ConfigError(f"this {type(self).__name__} is closed: make a new one")

    def reset(self) -> VecEnvObs:
        self._check_open()
        obs = self._batch.reset(self._seeds, None)
        self._seeds = [None] * self.num_envs
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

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

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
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
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attributes of the (identical) envs: spaces, spec, config, reward terms..."""
        return [getattr(self._proto, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Attributes are shared by all envs of the batch; setting one sets it for all."""
        setattr(self._proto, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """``state`` returns each env's true state; other methods run on a prototype env."""
        idx = self._indices(indices)
        if method_name == "state":
            return [self._batch.state(i) for i in idx]
        fn = getattr(self._proto, method_name)
        return [fn(*method_args, **method_kwargs) for _ in idx]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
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
