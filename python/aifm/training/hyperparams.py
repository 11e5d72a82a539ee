"""Training configurations (rl-baselines3-zoo style): ``training_configs/<algo>.yml``.

Each file holds one algorithm's hyperparameters, keyed by environment id
(``AIFM/Heading-v0:``) with a ``default:`` entry used for ids that are not listed. An entry is
made of stable-baselines3 constructor keywords (``learning_rate``, ``n_steps``, ``gamma``...)
plus the reserved keys of :data:`RESERVED_KEYS`:

========================  =================================================================
``n_envs``                number of environments in the native batch (int ≥ 1)
``n_timesteps``           environment steps to train for (all envs together)
``policy``                policy alias, e.g. ``MlpPolicy``
``normalize``             ``true``/``false`` or a mapping of ``VecNormalize`` keywords
                          (``norm_obs``, ``norm_reward``, ``clip_obs``, ``clip_reward``...)
``env_kwargs``            environment configuration, as for :class:`aifm.AifmEnv`
``policy_kwargs``         mapping of policy keywords; ``activation_fn`` is a name
                          (``tanh``, ``relu``, ``elu``, ``leaky_relu``, ``gelu``, ``silu``)
``seed``                  default seed of the run (the CLI's ``--seed`` wins)
``noise_type``            off-policy action noise: ``normal`` or ``ornstein-uhlenbeck``
``noise_std``             its standard deviation (action units)
``smoothness``            ``{coef, sigma, temporal}``: CAPS action smoothness for PPO/A2C
                          (:mod:`aifm.training.smoothness`; needs ``ent_coef > 0``)
========================  =================================================================

Schedules are strings: ``lin_3e-4`` decays linearly from 3e-4 to 0 over the run (SB3's
``progress_remaining`` × value), accepted for ``learning_rate``, ``clip_range`` and
``clip_range_vf``. YAML 1.1 reads ``1e6`` as a string: write ``1.0e+6`` or ``!!float 1e6``
(numeric strings are accepted for numeric reserved keys). Shared blocks may use YAML anchors.

The algorithm table (:data:`aifm.runs.ALGOS`) and YAML reading are in :mod:`aifm.runs` (a run
folder records them). :func:`load_hyperparams` reads an entry, :func:`lint_file` checks every
entry of a file (unknown keys, keys the algorithm does not accept, bad values, bad
``env_kwargs``) and :func:`build_model_kwargs` turns an entry into SB3 constructor keywords
(:func:`build_policy` its policy).
"""

from __future__ import annotations

import copy
import difflib
import inspect
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch.nn as nn
import yaml
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.utils import LinearSchedule

from .. import _core
from .._errors import ConfigError
from .._jsonutil import merge
from ..config import build_overrides, to_json
from ..envs.registry import ENV_SPECS, task_of, versioned
from ..runs import ALGOS, algo_class, read_yaml
from .smoothness import SmoothActorCriticPolicy, check_smoothness

__all__ = [
    "ACTIVATIONS",
    "RESERVED_KEYS",
    "SCHEDULE_KEYS",
    "Hyperparams",
    "build_model_kwargs",
    "build_policy",
    "config_dir",
    "default_config_file",
    "lint_entry",
    "lint_file",
    "load_hyperparams",
    "parse_overrides",
]

RESERVED_KEYS = (
    "n_envs",
    "n_timesteps",
    "policy",
    "normalize",
    "env_kwargs",
    "policy_kwargs",
    "seed",
    "noise_type",
    "noise_std",
    "smoothness",
)
"""Keys of an entry that are not SB3 constructor keywords (see the module docstring)."""

SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")
"""Keys whose value may be a ``lin_<value>`` schedule string."""

ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu", "gelu", "silu")
"""Names accepted for ``policy_kwargs.activation_fn``."""

_VECNORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon")
_NOISE_TYPES = ("normal", "ornstein-uhlenbeck")
_OFF_POLICY = ("sac", "td3")
# keywords of the SB3 constructors that the trainer sets itself
_MANAGED = ("env", "policy", "seed", "device", "verbose", "tensorboard_log", "_init_setup_model")


@dataclass
class Hyperparams:
    """One resolved entry of a training configuration.

    Attributes:
        algo: algorithm name (``"ppo"``...).
        env_id: environment id the entry is for.
        source: the file it came from.
        key: the top-level key used (the env id, or ``"default"``).
        values: the entry, as written (schedules still strings), after overrides.
    """

    algo: str
    env_id: str
    source: str
    key: str
    values: dict[str, Any] = field(default_factory=dict)

    @property
    def n_envs(self) -> int:
        return int(self.values.get("n_envs", 1))

    @property
    def n_timesteps(self) -> int:
        return int(float(self.values.get("n_timesteps", 1_000_000)))

    @property
    def policy(self) -> str:
        return str(self.values.get("policy", "MlpPolicy"))

    @property
    def env_kwargs(self) -> dict[str, Any]:
        return dict(self.values.get("env_kwargs") or {})

    def normalize_kwargs(self) -> dict[str, Any] | None:
        """``VecNormalize`` keywords, or None without normalisation. ``gamma`` defaults to the
        algorithm's discount (as rl-baselines3-zoo does)."""
        norm = self.values.get("normalize", False)
        if norm is False or norm is None:
            return None
        kw: dict[str, Any] = {} if norm is True else dict(norm)
        if "gamma" not in kw and "gamma" in self.values:
            kw["gamma"] = float(self.values["gamma"])
        return kw


def config_dir() -> Path:
    """The shipped ``training_configs/`` folder (repository root), or ``$AIFM_CONFIG_DIR``."""
    env = os.environ.get("AIFM_CONFIG_DIR")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        cand = parent / "training_configs"
        if cand.is_dir():
            return cand
    return Path.cwd() / "training_configs"


def default_config_file(algo: str) -> Path:
    """``training_configs/<algo>.yml``."""
    return config_dir() / f"{str(algo).lower()}.yml"


def _constructor_defaults(cls: type[Any]) -> dict[str, Any]:
    """Keyword → default (``inspect.Parameter.empty`` if none) of ``cls`` and of the bases
    its ``**kwargs`` reach."""
    out: dict[str, Any] = {}
    for klass in cls.__mro__:
        if "__init__" in klass.__dict__:
            params = inspect.signature(klass.__dict__["__init__"]).parameters
            for n, p in params.items():
                if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                    out.setdefault(n, p.default)
            if not any(p.kind == p.VAR_KEYWORD for p in params.values()):
                break
    out.pop("self", None)
    return out


def _numeric_default(default: Any) -> bool:
    """A constructor default that makes the keyword a number (int or float, not bool)."""
    return isinstance(default, (int, float)) and not isinstance(default, bool)


def _constructor_keys(cls: type[Any]) -> set[str]:
    return set(_constructor_defaults(cls))


def _policy_class(cls: type[Any], policy: str) -> type[Any]:
    aliases = getattr(cls, "policy_aliases", {})
    if policy not in aliases:
        raise ConfigError(
            f"policy = {policy!r} is not a {cls.__name__} policy: expected one of "
            f"{', '.join(sorted(aliases))}"
        )
    return aliases[policy]


def _as_number(value: Any, where: str, kind: type = float) -> float | int:
    if isinstance(value, bool):
        raise ConfigError(f"{where} = {value!r} must be a number")
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError as e:
            raise ConfigError(f"{where} = {value!r} must be a number") from e
    if not isinstance(value, (int, float)):
        raise ConfigError(f"{where} = {value!r} must be a number")
    if kind is int:
        if float(value) != int(value):
            raise ConfigError(f"{where} = {value!r} must be a whole number")
        return int(value)
    return float(value)


def _is_number(value: Any) -> bool:
    """A number, or a string of one (YAML 1.1 reads ``1e-3`` as a string); None passes (an
    unset optional)."""
    if value is None:
        return True
    try:
        _as_number(value, "")
    except ConfigError:
        return False
    return True


def parse_schedule(value: Any, where: str) -> Any:
    """``lin_<v>`` → ``LinearSchedule(v, 0, 1)`` (value × progress remaining); numbers pass."""
    if isinstance(value, str) and not value.startswith("lin_") and _is_number(value):
        return _as_number(value, where)  # YAML reads 1e-3 (no dot) as a string
    if isinstance(value, str):
        if not value.startswith("lin_"):
            raise ConfigError(
                f"{where} = {value!r}: a schedule must look like 'lin_3e-4' (or be a number)"
            )
        try:
            v = float(value[4:])
        except ValueError as e:
            raise ConfigError(f"{where} = {value!r}: cannot read the number after 'lin_'") from e
        if v < 0:
            raise ConfigError(f"{where} = {value!r} must not be negative")
        return LinearSchedule(v, 0.0, 1.0)
    return _as_number(value, where)


def _activation(name: Any, where: str) -> Any:
    table = {
        "tanh": nn.Tanh,
        "relu": nn.ReLU,
        "elu": nn.ELU,
        "leaky_relu": nn.LeakyReLU,
        "gelu": nn.GELU,
        "silu": nn.SiLU,
    }
    key = str(name).lower()
    if key not in table:
        raise ConfigError(f"{where} = {name!r}: expected one of {', '.join(ACTIVATIONS)}")
    return table[key]


def check_env_kwargs(env_id: str, env_kwargs: Any, where: str = "env_kwargs") -> dict[str, Any]:
    """Validate ``env_kwargs`` for ``env_id`` with the core (unknown keys, ranges); returns the
    fully resolved environment configuration."""
    if env_kwargs is None:
        env_kwargs = {}
    if not isinstance(env_kwargs, dict):
        raise ConfigError(f"{where} must be a mapping, got {type(env_kwargs).__name__}")
    if "render_mode" in env_kwargs:
        raise ConfigError(f"{where}.render_mode is set by the trainer/evaluator, remove it")
    task = task_of(env_id)
    try:
        over = build_overrides(**versioned(env_id, env_kwargs, env_kwargs.get("config")))
    except TypeError as e:
        raise ConfigError(f"{where}: {e}") from e
    try:
        resolved = _core.resolve_config_json(task, to_json(over))
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}") from e
    return json.loads(resolved)


def lint_entry(algo: str, env_id: str, entry: Any, where: str = "") -> None:
    """Check one entry: every key is reserved or an ``algo`` constructor keyword, values have
    the right types, ``policy_kwargs`` keys are accepted by the policy, ``env_kwargs`` is a
    valid environment configuration. Raises :class:`ConfigError` naming the key."""
    where = where or f"{algo}/{env_id}"
    if entry is None:
        entry = {}
    if not isinstance(entry, dict):
        raise ConfigError(f"{where}: an entry must be a mapping, got {type(entry).__name__}")
    cls = algo_class(algo)
    accepted = _constructor_keys(cls) - set(_MANAGED)
    for key in entry:
        if not isinstance(key, str):
            raise ConfigError(f"{where}: key {key!r} is not a string")
        if key in RESERVED_KEYS:
            continue
        if key in _MANAGED:
            raise ConfigError(f"{where}.{key} is set by the trainer and cannot be configured")
        if key not in accepted:
            close = difflib.get_close_matches(key, sorted(accepted) + list(RESERVED_KEYS), 1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(
                f"{where}.{key}: unknown key, not a reserved key nor accepted by "
                f"{cls.__name__}{hint}"
            )
    if "n_envs" in entry:
        n = _as_number(entry["n_envs"], f"{where}.n_envs", int)
        if n < 1:
            raise ConfigError(f"{where}.n_envs = {n} must be ≥ 1")
    if "n_timesteps" in entry:
        n = _as_number(entry["n_timesteps"], f"{where}.n_timesteps")
        if n <= 0:
            raise ConfigError(f"{where}.n_timesteps = {n} must be > 0")
    policy = entry.get("policy", "MlpPolicy")
    if not isinstance(policy, str):
        raise ConfigError(f"{where}.policy = {policy!r} must be a policy name such as MlpPolicy")
    policy_cls = _policy_class(cls, policy)
    norm = entry.get("normalize", False)
    if not isinstance(norm, (bool, dict)) and norm is not None:
        raise ConfigError(f"{where}.normalize = {norm!r} must be true, false or a mapping")
    if isinstance(norm, dict):
        for k in norm:
            if k not in _VECNORMALIZE_KEYS:
                raise ConfigError(
                    f"{where}.normalize.{k}: unknown VecNormalize keyword "
                    f"(expected {', '.join(_VECNORMALIZE_KEYS)})"
                )
    pk = entry.get("policy_kwargs") or {}
    if not isinstance(pk, dict):
        raise ConfigError(
            f"{where}.policy_kwargs must be a mapping (e.g. {{net_arch: [64, 64]}}), "
            f"got {type(pk).__name__}"
        )
    p_accepted = _constructor_keys(policy_cls) - {
        "observation_space",
        "action_space",
        "lr_schedule",
    }
    for k in pk:
        if k not in p_accepted:
            raise ConfigError(
                f"{where}.policy_kwargs.{k}: not accepted by {policy_cls.__name__} "
                f"(accepted: {', '.join(sorted(p_accepted))})"
            )
    if "activation_fn" in pk:
        _activation(pk["activation_fn"], f"{where}.policy_kwargs.activation_fn")
    for k in SCHEDULE_KEYS:
        if k in entry:
            parse_schedule(entry[k], f"{where}.{k}")
    defaults = _constructor_defaults(cls)
    for k, v in entry.items():
        if isinstance(v, str) and v.startswith("lin_") and k not in SCHEDULE_KEYS:
            raise ConfigError(
                f"{where}.{k} = {v!r}: schedules are supported for {', '.join(SCHEDULE_KEYS)}"
            )
        d = defaults.get(k)
        if _numeric_default(d) and k not in SCHEDULE_KEYS and not _is_number(v):
            raise ConfigError(
                f"{where}.{k} = {v!r} must be a number ({cls.__name__}'s default is {d!r})"
            )
    if "noise_type" in entry or "noise_std" in entry:
        if algo.lower() not in _OFF_POLICY:
            raise ConfigError(f"{where}: noise_type/noise_std only apply to {_OFF_POLICY}")
        nt = entry.get("noise_type", "normal")
        if nt not in _NOISE_TYPES:
            raise ConfigError(f"{where}.noise_type = {nt!r}: expected one of {_NOISE_TYPES}")
        std = _as_number(entry.get("noise_std", 0.1), f"{where}.noise_std")
        if std < 0:
            raise ConfigError(f"{where}.noise_std = {std} must be ≥ 0")
    if "smoothness" in entry:
        check_smoothness(algo, entry, where)
    if "seed" in entry:
        s = _as_number(entry["seed"], f"{where}.seed", int)
        if s < 0:
            raise ConfigError(f"{where}.seed = {s} must be ≥ 0")
    if env_id != "default":
        check_env_kwargs(env_id, entry.get("env_kwargs"), f"{where}.env_kwargs")
    elif entry.get("env_kwargs") is not None and not isinstance(entry["env_kwargs"], dict):
        raise ConfigError(f"{where}.env_kwargs must be a mapping")


def algo_of_file(path: str | Path) -> str:
    """The algorithm a config file is named for: its stem, or the part of it before the first
    ``_`` or ``-`` (``ppo_mine.yml``: ppo)."""
    stem = Path(path).stem.lower()
    head = re.split(r"[_-]", stem, maxsplit=1)[0]
    for name in (stem, head):
        if name in ALGOS:
            return name
    raise ConfigError(
        f"cannot tell the algorithm of {Path(path).name} from its name (expected "
        f"{'|'.join(ALGOS)}[_NAME].yml): pass --algo"
    )


def lint_file(path: str | Path, algo: str | None = None) -> list[str]:
    """Lint every entry of a training-config file. ``algo`` defaults to the algorithm the
    file is named for (``ppo.yml``, ``ppo_mine.yml``, ``sac-long.yml``; ``aifm lint-configs``
    sends ``rllib_*.yml`` to :func:`aifm.training.rllib.lint_file`). Returns the checked
    top-level keys; raises :class:`ConfigError` on the first problem."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"training config {p} does not exist")
    if algo is None:
        algo = algo_of_file(p)
    algo = algo.lower()
    algo_class(algo)
    data = read_yaml(p)
    known = set(ENV_SPECS) | {"default"}
    for key, entry in data.items():
        if key not in known:
            raise ConfigError(
                f"{p}: top-level key {key!r} is not an environment id nor 'default' "
                f"(expected {', '.join(sorted(known))})"
            )
        lint_entry(algo, key, entry, f"{p.name}:{key}")
    return list(data)


def _set_dotted(d: dict[str, Any], dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    cur = d
    for p in parts[:-1]:
        nxt = cur.get(p)
        if not isinstance(nxt, dict):
            nxt = {}
            cur[p] = nxt
        cur = nxt
    cur[parts[-1]] = value


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """``["learning_rate=lin_1e-3", "env_kwargs.max_episode_steps=200"]`` → nested mapping
    (values read as YAML)."""
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"hyperparameter override {item!r} must look like KEY=VALUE")
        k, v = item.split("=", 1)
        k = k.strip()
        if not k:
            raise ConfigError(f"hyperparameter override {item!r} has an empty key")
        try:
            val = yaml.safe_load(v)
        except yaml.YAMLError as e:
            raise ConfigError(f"hyperparameter override {item!r}: {e}") from e
        _set_dotted(out, k, val)
    return out


def load_hyperparams(
    algo: str,
    env_id: str,
    config_file: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
) -> Hyperparams:
    """Read the entry of ``env_id`` (or ``default``) from ``config_file`` (default
    ``training_configs/<algo>.yml``), apply ``overrides`` and lint the result."""
    algo = str(algo).lower()
    algo_class(algo)
    task_of(env_id)
    path = Path(config_file) if config_file is not None else default_config_file(algo)
    if not path.exists():
        if config_file is None:
            shipped = sorted(a for a in ALGOS if default_config_file(a).exists())
            raise ConfigError(
                f"no shipped training config for {algo} ({path} does not exist; shipped: "
                f"{', '.join(shipped)}): pass --config FILE"
            )
        raise ConfigError(f"training config {path} does not exist")
    data = read_yaml(path)
    if env_id in data:
        key = env_id
    elif "default" in data:
        key = "default"
    else:
        raise ConfigError(f"{path}: no entry for {env_id!r} and no 'default' entry")
    entry = data[key] or {}
    if not isinstance(entry, dict):
        raise ConfigError(f"{path}:{key}: an entry must be a mapping")
    values = merge(entry, overrides or {})
    lint_entry(algo, env_id, values, f"{path.name}:{key}")
    return Hyperparams(algo=algo, env_id=env_id, source=str(path), key=key, values=values)


def build_model_kwargs(hp: Hyperparams, n_actions: int = 2) -> dict[str, Any]:
    """SB3 constructor keywords of an entry (reserved keys removed, schedules, activation and
    action noise built). The caller adds ``policy``, ``env``, ``seed`` and ``device``."""
    kw: dict[str, Any] = {k: v for k, v in hp.values.items() if k not in RESERVED_KEYS}
    defaults = _constructor_defaults(algo_class(hp.algo))
    for k, v in kw.items():  # numbers YAML left as strings ("1e-3"), typed as the default
        d = defaults.get(k)
        if isinstance(v, str) and _numeric_default(d):
            if k not in SCHEDULE_KEYS:
                kw[k] = _as_number(v, k, int if isinstance(d, int) else float)
    for k in SCHEDULE_KEYS:
        if k in kw:
            kw[k] = parse_schedule(kw[k], k)
    pk = copy.deepcopy(hp.values.get("policy_kwargs") or {})
    if "activation_fn" in pk:
        pk["activation_fn"] = _activation(pk["activation_fn"], "policy_kwargs.activation_fn")
    if "smoothness" in hp.values:
        sm = check_smoothness(hp.algo, hp.values, hp.key)
        pk.update(
            smoothness_coef=sm["coef"],
            smoothness_sigma=sm["sigma"],
            smoothness_temporal=sm["temporal"],
            loss_ent_coef=float(hp.values["ent_coef"]),
        )
    if pk:
        kw["policy_kwargs"] = pk
    if "noise_type" in hp.values or "noise_std" in hp.values:
        std = float(hp.values.get("noise_std", 0.1))
        mean = np.zeros(n_actions)
        sigma = std * np.ones(n_actions)
        if hp.values.get("noise_type", "normal") == "normal":
            kw["action_noise"] = NormalActionNoise(mean, sigma)
        else:
            kw["action_noise"] = OrnsteinUhlenbeckActionNoise(mean, sigma)
    return kw


def build_policy(hp: Hyperparams) -> str | type[Any]:
    """The ``policy`` argument of the SB3 constructor: the entry's alias, or
    :class:`~aifm.training.smoothness.SmoothActorCriticPolicy` when it sets ``smoothness``
    (whose keywords :func:`build_model_kwargs` adds to ``policy_kwargs``)."""
    if "smoothness" in hp.values:
        return SmoothActorCriticPolicy
    return hp.policy
