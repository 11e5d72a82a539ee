"""Old import path of :mod:`aifm.training.train` (and of provenance, now in
:mod:`aifm._provenance`)."""

from __future__ import annotations

from ._provenance import core_sha256, versions
from .runs import run_folder_name
from .training.train import TrainResult, train
from .training.transports import TRANSPORTS

__all__ = ["TRANSPORTS", "TrainResult", "core_sha256", "run_folder_name", "train", "versions"]
