"""Old import path of :mod:`aifm.evaluation` (episodes, controllers, the report and
:func:`evaluate`)."""

from __future__ import annotations

from .evaluation.controllers import (
    BaselineController,
    PolicyController,
    load_run,
    make_controller,
)
from .evaluation.episodes import (
    POLICY_BLOCK,
    TEST_SEED,
    VALIDATION_SEED,
    Controller,
    Episode,
    check_eval_seeds,
    progress_reporter,
    replay,
    run_episodes,
    summarize,
)
from .evaluation.evaluate import EvalSettings, check_ray_options, evaluate
from .evaluation.report import markdown_table
from .runs import is_rllib_run, run_files

__all__ = [
    "POLICY_BLOCK",
    "TEST_SEED",
    "VALIDATION_SEED",
    "BaselineController",
    "Controller",
    "Episode",
    "EvalSettings",
    "PolicyController",
    "check_eval_seeds",
    "check_ray_options",
    "evaluate",
    "is_rllib_run",
    "load_run",
    "make_controller",
    "markdown_table",
    "progress_reporter",
    "replay",
    "run_episodes",
    "run_files",
    "summarize",
]
