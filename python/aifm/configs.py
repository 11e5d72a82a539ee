"""Old import path of :mod:`aifm.training.hyperparams` (and of the algorithm table and YAML
reading, now in :mod:`aifm.runs`)."""

from __future__ import annotations

from .runs import ALGOS, algo_class, read_yaml
from .training.hyperparams import (
    ACTIVATIONS,
    RESERVED_KEYS,
    SCHEDULE_KEYS,
    Hyperparams,
    algo_of_file,
    build_model_kwargs,
    check_env_kwargs,
    config_dir,
    default_config_file,
    lint_entry,
    lint_file,
    load_hyperparams,
    parse_overrides,
    parse_schedule,
)

__all__ = [
    "ACTIVATIONS",
    "ALGOS",
    "RESERVED_KEYS",
    "SCHEDULE_KEYS",
    "Hyperparams",
    "algo_class",
    "algo_of_file",
    "build_model_kwargs",
    "check_env_kwargs",
    "config_dir",
    "default_config_file",
    "lint_entry",
    "lint_file",
    "load_hyperparams",
    "parse_overrides",
    "parse_schedule",
    "read_yaml",
]
