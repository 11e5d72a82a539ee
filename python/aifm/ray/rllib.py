"""Old import path of :mod:`aifm.training.rllib` (RLlib training) and of the RLlib controller
(:mod:`aifm.evaluation.rllib`)."""

from __future__ import annotations

from ..evaluation.rllib import RLModuleController, load_controller
from ..runs import RLLIB_MODULE_DIR as MODULE_DIR
from ..runs import rllib_run_files as run_file_list
from ..training.rllib import DEFAULT_CONFIG, build_config, lint_file, read_entry, train

__all__ = [
    "DEFAULT_CONFIG",
    "MODULE_DIR",
    "RLModuleController",
    "build_config",
    "lint_file",
    "load_controller",
    "read_entry",
    "run_file_list",
    "train",
]
