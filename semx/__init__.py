"""semx: train and evaluate semantic exploration agents.

Layered rewards (geometry, objects, VLM semantics), the VLM query as an action, a three-phase
curriculum for DDPG, and pybullet indoor scenes rendered headless on the CPU.
"""

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("semx")
except _metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["Run", "__version__", "evaluate_run", "train"]


def __getattr__(name: str) -> object:  # lazy, so that ``import semx`` does not import torch
    """``semx.train``, ``semx.Run`` and ``semx.evaluate_run``, imported when first used."""
    if name in ("train", "Run"):
        from semx.training import run_training

        return getattr(run_training, name)
    if name == "evaluate_run":
        from semx.evaluation.run_evaluation import evaluate_run

        return evaluate_run
    raise AttributeError(f"module 'semx' has no attribute {name!r}")
