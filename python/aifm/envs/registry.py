"""The tasks and their Gymnasium ids, and their registration with Gymnasium.

The ids are declared once, in the core (``aifm_core::registry::ENV_SPECS``, read here through
``_core.env_specs()``): :data:`ENV_SPECS` maps every id to its task, configuration version and
time limit. :data:`ENV_IDS` maps each task name to its first id (a bare task name means it:
v0 for the first three tasks, v1 for the suite's) and :data:`LATEST_IDS` to its newest id.
Every entry point accepts a task name or an id
(:func:`task_of`, :func:`version_of`).

Version history (each registered id):

* ``AIFM/Tethered-v0``, ``AIFM/Cruise-v0``, ``AIFM/Heading-v0``: never released; kept so that
  earlier runs reproduce. True-state observation (optional white noise), the quadratic
  smoothness term, an ideal gearbox servo; the v1 drivetrain (issue 16) since its merge.
* ``AIFM/Tethered-v1``: the bed's instruments with their nominal noise.
* ``AIFM/Cruise-v1``, ``AIFM/Heading-v1``: observation from the onboard sensors and Mahony
  estimator (``observation="sensors"``; ``observation="state"`` gives the true-state block),
  servo backlash and deadband, an action-rate reward term (``action_rate_scale=0.05``), the
  v1 randomisation ranges (used with ``randomization.enabled``).
* ``AIFM/Altitude-v1``, ``AIFM/Gust-v1``, ``AIFM/Recovery-v1``, ``AIFM/Waypoints-v1`` (issue
  19; first version v1): track an altitude schedule with the throttle, hold altitude and
  heading through discrete gusts, recover from an upset, fly through 4 gates in order on a
  GNSS-like position fix (``docs/tasks.md``).

Every id takes ``setting="robust"`` (:data:`SETTINGS`): the robust evaluation setting the core
declares (turbulence at least moderate, domain randomisation on, worst-case sensors within
their datasheet ranges), applied before the other options.

The registered specs point at
:class:`aifm.envs.env.AifmEnv` and :class:`aifm.envs.vector.AifmVectorEnv`; the strings stored
by earlier releases (``aifm.env:AifmEnv``, ``aifm.vector:AifmVectorEnv``) still resolve.
"""

from __future__ import annotations

import json
from typing import Any

import gymnasium

from .. import _core
from .._errors import ConfigError
from .wrappers import registered_wrappers

__all__ = [
    "ENV_IDS",
    "ENV_SPECS",
    "LATEST_IDS",
    "SETTINGS",
    "TASKS",
    "default_config",
    "env_id_of",
    "register_envs",
    "task_of",
    "version_of",
    "versioned",
]

#: Every registered id: ``{"task", "version", "max_episode_steps"}`` (the core's table).
ENV_SPECS: dict[str, dict[str, Any]] = {
    s["id"]: {k: v for k, v in s.items() if k != "id"} for s in _core.env_specs()
}
TASKS = tuple(dict.fromkeys(s["task"] for s in ENV_SPECS.values()))
#: Task name -> its first id (what a bare task name means).
ENV_IDS = {s["task"]: i for i, s in sorted(ENV_SPECS.items(), key=lambda e: -e[1]["version"])}
#: The evaluation settings every id takes (``setting=...``; the core's ``registry::Setting``).
SETTINGS = ("default", "robust")
#: Task name -> its newest id.
LATEST_IDS = {s["task"]: i for i, s in sorted(ENV_SPECS.items(), key=lambda e: e[1]["version"])}

#: Where the registered specs point (strings stored in specs and pickles).
ENTRY_POINT = "aifm.envs.env:AifmEnv"
VECTOR_ENTRY_POINT = "aifm.envs.vector:AifmVectorEnv"


def task_of(env: str) -> str:
    """The task of an env id (``"AIFM/Heading-v0"``, ``"aifm:AIFM/Heading-v0"``) or task name
    (``"heading"``); raises :class:`ConfigError` for anything else."""
    if isinstance(env, str):
        e = env.removeprefix("aifm:")
        if e in TASKS:
            return e
        if e in ENV_SPECS:
            return str(ENV_SPECS[e]["task"])
    raise ConfigError(
        f"unknown environment {env!r}: expected a task name ({', '.join(TASKS)}) "
        f"or an env id ({', '.join(ENV_SPECS)})"
    )


def version_of(env: str) -> int:
    """The configuration version of an env id (``"AIFM/Heading-v1"`` -> 1); a task name is
    its first id's (``"heading"`` -> 0, ``"gust"`` -> 1); raises :class:`ConfigError` for
    anything else."""
    task = task_of(env)
    spec = ENV_SPECS.get(env.removeprefix("aifm:")) or ENV_SPECS[ENV_IDS[task]]
    return int(spec["version"])


def versioned(env: str, overrides: dict[str, Any], *given: dict[str, Any] | None) -> dict[str, Any]:
    """``overrides`` with the configuration version of the id ``env`` added, unless 0 or
    already given (in ``overrides`` or any of the ``given`` configuration dicts)."""
    v = version_of(env)
    if v == 0 or "version" in overrides or any(g and "version" in g for g in given):
        return overrides
    return {"version": v, **overrides}


def env_id_of(env: str) -> str:
    """The registered id of an env id or task name (``"heading"`` -> ``"AIFM/Heading-v0"``)."""
    task = task_of(env)
    e = env.removeprefix("aifm:")
    return e if e in ENV_SPECS else ENV_IDS[task]


def default_config(task: str) -> dict[str, Any]:
    """The full default configuration of a task (every key :class:`aifm.AifmEnv` accepts);
    ``task`` is a task name (``"heading"``) or an env id (``"AIFM/Heading-v0"``)."""
    config: dict[str, Any] = json.loads(
        _core.resolve_config_json(task_of(task), json.dumps({"version": version_of(task)}))
    )
    return config


def register_envs() -> None:
    """Register the environments with Gymnasium (idempotent).

    The registered ``max_episode_steps`` is the core's default time limit, and the registered
    additional wrapper :class:`aifm.envs.wrappers.SyncTimeLimit` keeps the core's limit equal to
    Gymnasium's ``TimeLimit``: ``gymnasium.make(id, max_episode_steps=N)`` and
    ``gymnasium.make(id, config={"max_episode_steps": N})`` end episodes at the same step,
    with ``is_success`` and the metrics in the last ``info``. ``gymnasium.make_vec`` still
    returns the native :class:`aifm.envs.vector.AifmVectorEnv` (which takes ``max_episode_steps``
    itself)."""
    for env_id, spec in ENV_SPECS.items():
        if env_id in gymnasium.registry:
            continue
        limit = int(spec["max_episode_steps"])
        gymnasium.register(
            id=env_id,
            entry_point=ENTRY_POINT,
            kwargs={"task": env_id},
            max_episode_steps=limit,
            additional_wrappers=registered_wrappers(limit),
            vector_entry_point=VECTOR_ENTRY_POINT,
        )
