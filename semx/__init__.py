"""semx: train and evaluate semantic exploration agents.

Layered rewards (geometry, objects, VLM semantics), the VLM query as an action, a three-phase
curriculum for DDPG, and pybullet indoor scenes rendered headless on the CPU.
"""

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("semx")
except _metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
