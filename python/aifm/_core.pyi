"""Type stubs of the compiled core (``aifm._core``); checked against the module by
``python -m mypy.stubtest aifm._core`` in ``make lint``."""

from collections.abc import Sequence
from typing import Any, Self, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "ActionError",
    "ActionTypeError",
    "ActorLost",
    "AifmError",
    "AsyncBatchEnv",
    "AsyncOrderError",
    "Baseline",
    "BatchEnv",
    "ConfigError",
    "Env",
    "MissingDependency",
    "MlpPolicy",
    "ProtocolMismatch",
    "ResetMaskError",
    "ResetMaskTypeError",
    "ResetNeeded",
    "ServerGone",
    "ShardBusy",
    "ShmClient",
    "ShmError",
    "ShmTimeout",
    "TrimError",
    "bench_batch",
    "built_source_hash",
    "core_version",
    "default_config_json",
    "env_specs",
    "error_classes",
    "params_json",
    "resolve_config_json",
    "shm_cleanup",
    "shm_protocol",
    "shm_serve",
    "tethered_study",
    "tethered_study_defaults",
]

# The exception tree (bindings/python/src/errors.rs; re-exported by aifm.errors).
class AifmError(Exception): ...
class ConfigError(AifmError, ValueError): ...
class TrimError(ConfigError): ...
class ActionError(AifmError, ValueError): ...
class ActionTypeError(ActionError, TypeError): ...
class ResetMaskError(ConfigError, AssertionError): ...
class ResetMaskTypeError(ConfigError, TypeError, AssertionError): ...
class ResetNeeded(AifmError, RuntimeError): ...
class ShmError(AifmError): ...
class ServerGone(ShmError): ...
class ShmTimeout(ShmError): ...
class ProtocolMismatch(ShmError): ...
class ShardBusy(ShmError): ...
class ActorLost(AifmError): ...
class MissingDependency(AifmError, ImportError): ...
class AsyncOrderError(AifmError, RuntimeError): ...

def error_classes() -> list[type[AifmError]]:
    """Every exception class of the binding's table, parents first."""

@final
class Env:
    """One environment of the Rust core (use :class:`aifm.AifmEnv` for Gymnasium)."""

    def __new__(cls, task: str, config_json: str | None = None) -> Self: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def action_dim(self) -> int: ...
    @property
    def control_dt(self) -> float: ...
    @property
    def task(self) -> str: ...
    @property
    def elapsed_steps(self) -> int: ...
    @property
    def max_episode_steps(self) -> int: ...
    def obs_fields(self) -> list[dict[str, Any]]: ...
    def term_names(self) -> list[str]: ...
    def metric_names(self) -> list[str]: ...
    def config_json(self) -> str: ...
    def trim_json(self) -> str | None: ...
    def gates(self) -> tuple[list[list[float]], int] | None:
        """The waypoint task's gate centres (world frame [m]) and the number passed."""
    def reset(
        self,
        seed: int | None = None,
        target_heading: float | None = None,
        initial_heading: float | None = None,
        gates: Sequence[Sequence[float]] | None = None,
    ) -> npt.NDArray[np.float32]:
        """Start an episode. ``seed``: 0..=2**64-1; ``target_heading`` [rad]: the heading
        task's target relative to the start heading (> 0 left); ``initial_heading`` [rad]: the
        start heading in the world frame (yaw from world +x, > 0 counter-clockwise seen from
        above). ``state()["target_heading_rad"]`` is the absolute (world-frame) target.
        ``gates`` (waypoints task): 4 gate centres [m] relative to the start, in the start
        heading's frame (x forward, y left, z up)."""
    def step(
        self, a0: float, a1: float
    ) -> tuple[
        npt.NDArray[np.float32],
        float,
        bool,
        bool,
        bool,
        list[float],
        tuple[bool, list[float]] | None,
    ]: ...
    def state(self) -> dict[str, Any]:
        """The true state (see :meth:`aifm.AifmEnv.state`): world frame fixed, z up, origin
        below the start point; its x axis does not follow the random start heading."""
    def rng_state(self) -> tuple[list[int], str]: ...
    def set_rng_state(self, seed: list[int], pos: str) -> None: ...

@final
class Baseline:
    """The classical baseline controller of a task (observation → action)."""

    def __new__(cls, task: str, trim_throttle: float, control_dt: float, obs_dim: int) -> Self: ...
    def reset(self) -> None: ...
    def act(self, obs: npt.NDArray[np.float32]) -> tuple[float, float]: ...

@final
class MlpPolicy:
    """A flat policy file (``aifm export --format flat``) run by the core."""

    def __new__(cls, path: str) -> Self: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def act_dim(self) -> int: ...
    def metadata(self, key: str) -> str | None: ...
    def act(self, obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]: ...

@final
class BatchEnv:
    """N environments of one task stepped together on a thread pool (GIL released)."""

    def __new__(
        cls,
        task: str,
        num_envs: int,
        config_json: str | None = None,
        configs_json: list[str] | None = None,
        num_threads: int = 0,
        autoreset_mode: str = "same_step",
    ) -> Self: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def num_threads(self) -> int: ...
    def reset(
        self,
        seeds: list[int | None],
        mask: npt.NDArray[np.bool_] | None = None,
        options: list[tuple[float | None, float | None]] | None = None,
    ) -> npt.NDArray[np.float32]: ...
    def step(self, actions: npt.NDArray[np.float32]) -> dict[str, npt.NDArray[Any]]: ...
    def state(self, i: int) -> dict[str, Any]: ...
    def targets(self) -> dict[str, npt.NDArray[np.float64]]:
        """The ``target_*`` entries of every env's state, as float64 arrays of shape (N,)."""

@final
class AsyncBatchEnv:
    """N environments stepped asynchronously by worker threads (EnvPool's ``send``/``recv``)."""

    def __new__(
        cls,
        task: str,
        num_envs: int,
        batch_size: int,
        config_json: str | None = None,
        configs_json: list[str] | None = None,
        num_threads: int = 0,
        autoreset_mode: str = "same_step",
    ) -> Self: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def batch_size(self) -> int: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def num_threads(self) -> int: ...
    @property
    def in_flight(self) -> int: ...
    def async_reset(self, seeds: list[int | None]) -> None: ...
    def send(self, actions: npt.NDArray[np.float32], env_ids: npt.NDArray[np.int64]) -> None: ...
    def recv(self) -> dict[str, npt.NDArray[Any]]: ...
    def state(self, i: int) -> dict[str, Any]: ...

def default_config_json(task: str) -> str: ...
def env_specs() -> list[dict[str, Any]]:
    """Every registered environment id: ``id``, ``task``, ``version``, ``max_episode_steps``."""

def resolve_config_json(task: str, config_json: str | None = None) -> str: ...
def params_json(preset: str, path: str | None = None) -> str: ...
def tethered_study_defaults() -> str:
    """The seed paper's study settings (``TetheredStudy::default``) as JSON."""

def tethered_study(
    offsets_mm: list[float] | None = None,
    speed: float | None = None,
    theta_a_deg: float | None = None,
    frequency: float | None = None,
    throttle: float | None = None,
    cycles: int | None = None,
    settle: float | None = None,
    params_json: str | None = None,
) -> list[tuple[str, dict[str, list[float]]]]: ...
def bench_batch(
    task: str,
    num_envs: int,
    num_threads: int = 0,
    steps: int = 100,
    config_json: str | None = None,
) -> float: ...
def core_version() -> str: ...
def built_source_hash() -> str:
    """SHA-256 (hex) of the Rust sources the extension was built from
    (``bindings/python/build.rs``); ``aifm.checkout_source_hash(root)`` computes the same
    from a checkout's files."""

@final
class ShmClient:
    """Learner side of the shared-memory transport: the shards of one run of ``aifm-server``
    (see :class:`aifm.shm.ShmVectorEnv` and ``docs/shm_protocol.md``)."""

    def __new__(
        cls,
        run_id: str,
        shards: list[int] | None = None,
        wait: str = "hybrid",
        spin_us: float = 200.0,
        timeout: float = 1.0,
        step_timeout: float = 60.0,
        connect_timeout: float = 5.0,
        copy_obs: bool = False,
    ) -> Self: ...
    def make(self, spec_json: str) -> list[str]: ...
    def spaces(self) -> list[str]: ...
    def reset(
        self,
        seeds: list[int | None],
        mask: npt.NDArray[np.bool_] | None = None,
        options: list[tuple[float | None, float | None]] | None = None,
    ) -> npt.NDArray[np.float32]: ...
    def step(self, actions: npt.NDArray[np.float32]) -> dict[str, npt.NDArray[Any]]: ...
    def targets(self) -> dict[str, npt.NDArray[np.float64]]:
        """The task targets of the envs reset by the last ``reset`` or by the last ``step``
        that reset some env (zero for the other envs): float64 arrays of shape (N,) keyed
        like ``BatchEnv.targets()`` (``target_heading_rad``, ...)."""
    def state_json(self, i: int) -> str: ...
    def close(self, shutdown: bool = False) -> None: ...
    def reconnect(self) -> None: ...
    @property
    def run_id(self) -> str: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def num_threads(self) -> int: ...
    @property
    def shards(self) -> list[int]: ...
    @property
    def shard_info(self) -> list[str]: ...
    @property
    def last_compute_ns(self) -> list[int]: ...
    @property
    def copy_obs(self) -> bool: ...
    @copy_obs.setter
    def copy_obs(self, value: bool) -> None: ...
    @property
    def broken(self) -> str | None: ...

def shm_serve(argv: list[str]) -> None: ...
def shm_cleanup() -> int: ...
def shm_protocol() -> dict[str, Any]: ...
