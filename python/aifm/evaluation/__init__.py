"""Evaluation of controllers on fixed seeds.

* :mod:`~aifm.evaluation.episodes` — the episode runner (local, in training, on Ray actors),
  the seeds and the statistics;
* :mod:`~aifm.evaluation.controllers` — the baseline and the SB3 policies as batch
  controllers, built from ``"pid"`` or a run folder; :mod:`~aifm.evaluation.rllib` — an RLlib
  run's policy (needs Ray);
* :mod:`~aifm.evaluation.report` — the Markdown table, ``evaluation.json`` and the pictures;
* :mod:`~aifm.evaluation.evaluate` — :func:`evaluate` (``aifm evaluate``), local or on Ray.
"""

from __future__ import annotations

from .controllers import BaselineController, PolicyController, make_controller
from .episodes import TEST_SEED, VALIDATION_SEED, Episode, run_episodes, summarize
from .evaluate import EvalSettings, evaluate

__all__ = [
    "TEST_SEED",
    "VALIDATION_SEED",
    "BaselineController",
    "Episode",
    "EvalSettings",
    "PolicyController",
    "evaluate",
    "make_controller",
    "run_episodes",
    "summarize",
]
