"""The tests' one way to run a Trainer to its end and close it (workers included)."""

from __future__ import annotations

from typing import Any

from semx.training.trainer import Trainer


def run_trainer(spec: Any, *callbacks: Any) -> tuple[Trainer, Any]:
    """``(trainer, result)`` of ``Trainer(spec, callbacks).run()``, closed even when it raises."""
    trainer = Trainer(spec, callbacks=list(callbacks))
    try:
        result = trainer.run()
    finally:
        trainer.close()
    return trainer, result
