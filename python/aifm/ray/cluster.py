"""Joining or starting Ray, actor options and the errors of the Ray integration."""

from __future__ import annotations

import contextlib
import os
import socket
import warnings
from typing import Any

import ray
from ray.exceptions import ObjectLostError, RayActorError, RayTaskError

from .. import _core
from .._errors import AifmError, ConfigError
from .._provenance import core_sha256
from .._validate import check_int, check_real
from ..errors import ActorLost

__all__ = [
    "ActorLost",
    "ActorPool",
    "actor_options",
    "check_builds",
    "check_fits",
    "check_seconds",
    "default_num_actors",
    "get",
    "init",
    "shutdown",
    "wait_started",
]

#: How long :func:`init` waits for a TCP answer from a ``host:port`` address [s].
CONNECT_TIMEOUT = 5.0


def init(address: str | None = None, **kwargs: Any) -> dict[str, Any]:
    """Make sure this process is connected to Ray and return its cluster resources.

    Already connected: nothing changes. Otherwise ``address`` (``"auto"``, ``"ray://..."``,
    ``"host:port"``; None or ``"local"``: Ray's default — the cluster of ``RAY_ADDRESS``, else
    one started with ``ray start`` on this machine, else a new local instance, without the
    dashboard) and ``kwargs`` go to ``ray.init``. A ``host:port`` or ``ray://host:port`` (also
    from ``RAY_ADDRESS``) where nothing answers raises :class:`ConfigError` within
    :data:`CONNECT_TIMEOUT` seconds (Ray itself would retry for minutes)."""
    if not ray.is_initialized():
        opts: dict[str, Any] = {"log_to_driver": True}
        if address in (None, "", "local"):
            address = None  # Ray's default: RAY_ADDRESS, a `ray start` cluster here, or new
            if not os.environ.get("RAY_ADDRESS"):
                opts["include_dashboard"] = False
            else:
                _check_answers(os.environ["RAY_ADDRESS"], "RAY_ADDRESS=")
        else:
            _check_answers(str(address))
        opts.update(kwargs)
        try:
            ray.init(address=address, **opts)
        except (ConnectionError, ValueError, RuntimeError) as e:
            raise ConfigError(f"cannot connect to Ray at {address!r}: {e}") from e
    return dict(ray.cluster_resources())


def _check_answers(address: str, where: str = "") -> None:
    """Refuse a ``host:port`` address (a GCS) or ``ray://host:port`` (a Ray Client server)
    where no TCP connection can be made; ``where`` says where the address came from."""
    rest = address[len("ray://") :] if address.startswith("ray://") else address
    host, sep, port = rest.rpartition(":")
    if not sep or not host or "://" in rest or not port.isdigit():
        return  # "auto", or a form Ray itself rejects with its own message
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT):
            pass
    except OSError as e:
        raise ConfigError(
            f"cannot connect to Ray at {where}{address!r}: nothing answers there ({e}); check "
            "the address, or start the head node with `ray start --head --port PORT`"
        ) from None


def shutdown() -> None:
    """Disconnect from Ray (stops a local instance this process started)."""
    if ray.is_initialized():
        ray.shutdown()


def default_num_actors(cpus_per_actor: float = 1.0) -> int:
    """One actor per ``cpus_per_actor`` CPUs of the cluster (at least one)."""
    cpus = float(ray.cluster_resources().get("CPU", 1.0))
    return max(1, int(cpus // max(cpus_per_actor, 1e-9)))


def check_fits(num_actors: int, num_cpus: float) -> None:
    """Refuse a pool the cluster can never place (Ray would wait for it forever)."""
    total = float(ray.cluster_resources().get("CPU", 0.0))
    if num_actors * num_cpus > total + 1e-9:
        raise ConfigError(
            f"{num_actors} actors x {num_cpus:g} CPUs do not fit the cluster's {total:g} CPUs: "
            "lower num_actors, or num_cpus (e.g. 0.5: a reservation, not a thread limit)"
        )


def wait_started(
    refs: list[Any],
    timeout: float,
    doing: str = "starting (is the same aifm installed on every node?)",
) -> list[Any]:
    """The answers of freshly created actors, or a clear error if they cannot be placed in
    ``timeout`` seconds (CPUs held by other actors) or die while starting (``doing``): an
    aifm error of the actor's constructor as itself, a death as :class:`ActorLost`."""
    try:
        return [get(r, timeout=timeout) for r in refs]
    except ray.exceptions.GetTimeoutError as e:
        free = ray.available_resources().get("CPU", 0.0)
        raise ActorLost(
            f"actors did not start within {timeout:g} s: the cluster has {free:g} CPUs free "
            "(other actors hold the rest); close other envs/pools or lower num_cpus"
        ) from e
    except Exception as e:
        if not is_actor_death(e):
            raise
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ActorLost(f"an actor died while {doing}: {first}") from e


def check_builds(infos: list[dict[str, Any]]) -> None:
    """Refuse actors running another aifm version than the driver; warn if they loaded
    another build of the same version (bits may then differ from this machine's)."""
    mine, sha = _core.core_version(), core_sha256()
    for info in infos:
        if info.get("core_version") != mine:
            raise ConfigError(
                f"an actor on {info.get('host')} runs aifm {info.get('core_version')}, this "
                f"driver {mine}: install the same version on every node"
            )
        if info.get("core_sha256") != sha:
            warnings.warn(
                f"aifm.ray: the actor on {info.get('host')} loaded another build of aifm {mine} "
                f"(core sha256 {str(info.get('core_sha256'))[:12]} vs {str(sha)[:12]}): its "
                "results may differ from this machine's in the last bits",
                RuntimeWarning,
                stacklevel=3,
            )
            return


def actor_options(num_cpus: float, extra: dict[str, Any] | None) -> dict[str, Any]:
    """Options of our actors: ``num_cpus``, no automatic restarts (the driver replaces dead
    actors itself, deterministically), plus the user's ``extra`` (resources, scheduling
    strategy, runtime_env...)."""
    if extra is not None and not isinstance(extra, dict):
        raise ConfigError(f"actor_options must be a dict of ray.remote options, got {extra!r}")
    reserved = sorted(set(extra or {}) & {"num_cpus", "max_restarts", "max_task_retries"})
    if reserved:
        raise ConfigError(
            f"actor_options may not set {reserved}: num_cpus has its own argument, and Ray's "
            "own restarts would bring an actor back without its state (aifm replaces dead "
            "actors itself)"
        )
    num_cpus = check_real("num_cpus", num_cpus, "CPUs per actor")
    if not num_cpus > 0:
        raise ConfigError(f"num_cpus = {num_cpus!r} must be positive")
    opts: dict[str, Any] = {"num_cpus": num_cpus, "max_restarts": 0, "max_task_retries": 0}
    opts.update(extra or {})
    return opts


def _session() -> str | None:
    """This process's Ray session: the id of the node its driver runs on (new for every
    Ray instance), None when not connected."""
    if not ray.is_initialized():
        return None
    try:
        return str(ray.get_runtime_context().get_node_id())
    except Exception:  # pragma: no cover - a client without node ids: connected is enough
        return "connected"


def check_seconds(name: str, value: Any) -> float:
    """A positive, finite duration [s] (numpy numbers accepted, bools not), else ConfigError."""
    v = check_real(name, value, "s")
    if not v > 0:
        raise ConfigError(f"{name} = {v!r} must be a positive number [s]")
    return v


def kill(actor: Any) -> None:
    """Kill an actor for good (nothing happens if it is already dead)."""
    with contextlib.suppress(Exception):
        ray.kill(actor, no_restart=True)


class ActorPool:
    """Actors of one class (with an ``info()`` method, see :mod:`aifm.ray.actors`), started
    together and replaced one at a time by their owner: the actors of a
    :class:`aifm.ray.RayVectorEnv` and of a :class:`aifm.ray.DistributedEvaluator`.

    The constructor checks the options, joins Ray (:func:`init`) and makes nothing yet;
    :meth:`start` places the actors, :meth:`replace` swaps a dead one for a new one (at most
    ``max_replacements`` times over the pool's life), :meth:`close` kills them all."""

    def __init__(
        self,
        cls: type,
        num_cpus: float,
        options: dict[str, Any] | None,
        max_replacements: int,
        start_timeout: float,
        address: str | None,
    ) -> None:
        opts = actor_options(num_cpus, options)
        self.num_cpus = float(opts["num_cpus"])
        self.max_replacements = check_int("max_replacements", max_replacements, 0, 2**31 - 1)
        self.start_timeout = check_seconds("start_timeout", start_timeout)
        init(address)
        try:
            self._remote: Any = ray.remote(cls).options(**opts)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"actor_options: {e}") from e
        self.replaced = 0
        self.actors: list[Any] = []
        self._session = _session()

    def check_usable(self, what: str) -> None:
        """Refuse a closed pool, or one whose Ray session is gone (``ray.shutdown()``, maybe
        followed by another ``ray.init()``): its handles would start a new local Ray
        instance and fail with a bare ``Exception``. ``what`` names the owner."""
        if not self.actors:
            raise ConfigError(f"this {what} is closed (its actors are gone): make a new one")
        if _session() != self._session:
            raise ConfigError(
                f"Ray was shut down after this {what} was made (aifm.ray.shutdown or "
                "ray.shutdown): its actors are gone; make a new one"
            )

    def default_size(self) -> int:
        """One actor per ``num_cpus`` CPUs of the cluster (at least one)."""
        return default_num_actors(self.num_cpus)

    def start(self, args: list[tuple[Any, ...]]) -> list[dict[str, Any]]:
        """One actor per entry of ``args`` (its constructor's arguments); their ``info()``
        once all are up (same aifm build checked). On any error they are killed."""
        check_fits(len(args), self.num_cpus)
        self.actors = [self._remote.remote(*a) for a in args]
        try:
            infos = wait_started([a.info.remote() for a in self.actors], self.start_timeout)
            check_builds(infos)
        except BaseException:
            self.close()
            raise
        return infos

    def replace(
        self,
        k: int,
        args: tuple[Any, ...],
        error: BaseException,
        what: str,
        doing: str | None = None,
    ) -> None:
        """Kill actor ``k`` (``what``, for messages) and start a new one with ``args`` in its
        place (``doing``: what its start does, for messages), or raise :class:`ActorLost`
        once ``max_replacements`` are used up."""
        if self.replaced >= self.max_replacements:
            raise ActorLost(
                f"{what} was lost after {self.replaced} replacements "
                f"(max_replacements = {self.max_replacements}): {error}"
            ) from error
        kill(self.actors[k])
        self.actors[k] = self._remote.remote(*args)
        self.replaced += 1
        doing = doing or f"replacing {what}"
        wait_started([self.actors[k].info.remote()], self.start_timeout, doing)

    def close(self) -> None:
        """Kill the actors; after ``ray.shutdown()`` they are gone already, and killing them
        would start a new local Ray instance (also from ``__del__`` at exit)."""
        if _session() == self._session:
            for a in self.actors:
                kill(a)
        self.actors = []


def get(ref: Any, timeout: float | None = None) -> Any:
    """``ray.get`` that re-raises an error of aifm raised inside an actor as itself."""
    try:
        return ray.get(ref, timeout=timeout)
    except RayTaskError as e:
        cause = getattr(e, "cause", None)
        if isinstance(cause, (AifmError, ValueError, TypeError)):
            raise cause from None
        raise


def is_actor_death(e: BaseException) -> bool:
    """Whether ``e`` means the actor is gone: its process died or was killed, or its result
    was lost with its node (``ObjectLostError``, incl. ``OwnerDiedError``)."""
    return isinstance(e, (RayActorError, ObjectLostError))
