"""The classes our Ray actors run (plain classes; made remote with ``ray.remote`` at use).

* :class:`BatchWorker` hosts one shard of a vector env: an ``aifm._core.BatchEnv`` stepped
  in one call per step of the whole shard, and replays a recorded history into a fresh batch
  (for replacing a dead actor).
* :class:`EvalWorker` evaluates chunks of seeds with controllers shipped as
  :class:`aifm.ray.evaluate.ControllerRecipe` (built once per actor and kept).
"""

from __future__ import annotations

import os
import socket
from typing import Any

import numpy as np

from .. import _core
from .._provenance import core_sha256
from ..evaluation.episodes import run_episodes, torch_threads

__all__ = ["BatchWorker", "EvalWorker", "replay_log"]


def _where() -> dict[str, Any]:
    """Where an actor runs and which core it loaded (the driver compares the builds)."""
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "core_version": _core.core_version(),
        "core_sha256": core_sha256(),
    }


def replay_log(batch: Any, log: list[tuple[Any, ...]]) -> None:
    """Apply a shard history to ``batch``: ``("reset", seeds, mask, options)`` and
    ``("steps", actions)`` with ``actions`` of shape (T, n, 2), in order."""
    for op in log:
        if op[0] == "reset":
            batch.reset(op[1], op[2], *([op[3]] if op[3] is not None else []))
        elif op[0] == "steps":
            for a in op[1]:
                batch.step(np.ascontiguousarray(a))
        else:  # pragma: no cover - the driver writes only these two
            raise ValueError(f"unknown history entry {op[0]!r}")


class BatchWorker:
    """One shard of a :class:`aifm.ray.RayVectorEnv`: ``num_envs`` envs in a Rust batch.

    Arguments as for ``aifm._core.BatchEnv`` (configuration as JSON, per-env JSON list,
    ``num_threads``, autoreset mode name); ``log`` is a history to replay first. An error of
    the batch's constructor (e.g. a thread pool the node cannot start) is raised by
    :meth:`info`, so the driver gets aifm's error rather than an actor death."""

    def __init__(
        self,
        task: str,
        num_envs: int,
        config_json: str,
        per_env: list[str] | None,
        num_threads: int,
        mode: str,
        log: list[tuple[Any, ...]] | None = None,
    ) -> None:
        self.error: Exception | None = None
        try:
            self.batch = _core.BatchEnv(task, num_envs, config_json, per_env, num_threads, mode)
        except Exception as e:
            self.error = e
            return
        if log:  # a failure here kills the actor: the driver reports a failed replacement
            replay_log(self.batch, log)

    def info(self) -> dict[str, Any]:
        if self.error is not None:
            raise self.error
        return {
            "num_envs": self.batch.num_envs,
            "obs_dim": self.batch.obs_dim,
            "num_threads": self.batch.num_threads,
            **_where(),
        }

    def reset(
        self,
        seeds: list[int | None],
        mask: np.ndarray | None,
        options: list[tuple[float | None, float | None]] | None = None,
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The observations and the task targets (``BatchEnv.targets``) after the reset."""
        extra = [] if options is None else [options]  # no options: the two-argument call
        return self.batch.reset(seeds, mask, *extra), self.batch.targets()

    def step(self, actions: np.ndarray) -> dict[str, Any]:
        """``BatchEnv.step``, plus ``targets`` when an env was reset (autoreset): the targets
        travel with the step, not in a second round trip."""
        out: dict[str, Any] = self.batch.step(np.ascontiguousarray(actions, dtype=np.float32))
        if out["was_reset"].any() or out["done"].any():  # NEXT_STEP / SAME_STEP resets
            out["targets"] = self.batch.targets()
        return out

    def state(self, i: int) -> dict[str, Any]:
        return self.batch.state(int(i))


class EvalWorker:
    """Evaluates chunks of seeds (see :func:`aifm.ray.run_episodes`).

    Args:
        num_threads: env-stepping threads inside the actor.
        torch_threads: threads of the policy's forward passes (1, as locally)."""

    def __init__(self, num_threads: int = 1, torch_threads: int = 1) -> None:
        self.num_threads = int(num_threads)
        self.torch_threads = int(torch_threads)
        self._controllers: dict[str, Any] = {}

    def info(self) -> dict[str, Any]:
        return _where()

    def run(
        self,
        recipe: Any,
        env_id: str,
        seeds: list[int],
        env_kwargs: dict[str, Any],
        record: list[int],
    ) -> list[Any]:
        """Episodes of ``seeds`` (in order) with the recipe's controller; ``record`` indexes
        the episodes whose actions are kept."""
        ctl = self._controllers.get(recipe.key)
        if ctl is None:
            ctl = self._controllers[recipe.key] = recipe.build()
        with torch_threads(self.torch_threads):
            return run_episodes(
                ctl,
                env_id,
                seeds,
                env_kwargs,
                batch=len(seeds),
                record=record,
                num_threads=self.num_threads,
            )
