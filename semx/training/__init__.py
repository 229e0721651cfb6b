"""Training: the curriculum loop and its collectors, its state and checkpoints, the run folder,
the run's health, the callbacks, and ``train(spec) -> Run`` (:mod:`semx.training.run_training`).

The names below are importable from ``semx.training`` itself, each imported when first used
(``semx.training.events`` stays torch-free for a command line tool that only subclasses
:class:`Callback`).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from semx.training.callbacks import run_callbacks
    from semx.training.events import Callback, StepEvent, TrainResult
    from semx.training.health import health_metadata
    from semx.training.run_folder import RunFolder, vlm_stats
    from semx.training.run_training import Run, train
    from semx.training.trainer import Trainer

#: each name, and the module of semx.training that holds it
_WHERE = {"Trainer": "trainer", "Callback": "events", "StepEvent": "events", "TrainResult": "events",
          "RunFolder": "run_folder", "vlm_stats": "run_folder", "health_metadata": "health",
          "run_callbacks": "callbacks", "train": "run_training", "Run": "run_training"}

__all__ = ["Callback", "Run", "RunFolder", "StepEvent", "TrainResult", "Trainer", "health_metadata", "run_callbacks",
           "train", "vlm_stats"]


def __getattr__(name: str) -> Any:
    where = _WHERE.get(name)
    if where is None:
        raise AttributeError(f"module 'semx.training' has no attribute {name!r}")
    return getattr(importlib.import_module(f"semx.training.{where}"), name)
