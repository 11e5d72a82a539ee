"""Environment configuration sources, merged into the JSON the core reads.

Every constructor of an env (:class:`aifm.AifmEnv`, the vector envs, the shm servers, the Ray
actors) takes the same sources — ``config_file`` (TOML or JSON), ``config``, keyword
overrides, ``params_file`` and ``params`` — merged by :func:`build_overrides` (later sources
win) and serialised by :func:`to_json`. The core holds every default and checks every key
(:func:`aifm.default_config` shows them).
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

from ._errors import ConfigError
from ._jsonutil import merge, plain

__all__ = ["build_overrides", "read_config_file", "to_json"]


def read_config_file(path: str | Path) -> dict[str, Any]:
    """The mapping of a ``.toml`` or ``.json`` configuration file; :class:`ConfigError` naming
    the file if it cannot be read or parsed."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise ConfigError(f"cannot read {p}: {e}") from e
    try:
        if p.suffix == ".toml":
            return tomllib.loads(text)
        if p.suffix == ".json":
            data: dict[str, Any] = json.loads(text)
            return data
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as e:
        raise ConfigError(f"{p}: {e}") from e
    raise ConfigError(f"{p}: configuration files must end in .toml or .json")


def to_json(overrides: dict[str, Any]) -> str:
    """Serialise overrides for the core (numpy numbers are accepted), naming any non-finite or
    non-JSON value."""
    value = plain(overrides)
    try:
        return json.dumps(value, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"configuration is not representable as JSON: {e}") from e


def build_overrides(
    params: dict[str, Any] | None = None,
    params_file: str | Path | None = None,
    config: dict[str, Any] | None = None,
    config_file: str | Path | None = None,
    **overrides: Any,
) -> dict[str, Any]:
    """Merge the configuration sources, later ones winning: ``config_file``, ``config``,
    keyword ``overrides`` (top-level keys of the environment configuration), ``params_file``
    and ``params`` (vehicle parameters, under the ``params`` key)."""
    out: dict[str, Any] = {}
    if config_file is not None:
        out = merge(out, read_config_file(config_file))
    if config is not None:
        if not isinstance(config, dict):
            raise ConfigError(f"config must be a dict, got {type(config).__name__}")
        out = merge(out, config)
    out = merge(out, overrides)
    if params_file is not None:
        out = merge(out, {"params": read_config_file(params_file)})
    if params is not None:
        if not isinstance(params, dict):
            raise ConfigError(f"params must be a dict, got {type(params).__name__}")
        out = merge(out, {"params": params})
    return out
