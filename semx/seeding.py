"""The one place every seed is derived.

A run has one root seed. Each consumer (an env, a detector, the replay buffer, an evaluation
episode) asks for a seed under a path of names and numbers, e.g. ``derive(root, "env", 0)``.
The same root and path always give the same seed, on any machine; different paths give
independent streams (NumPy's ``SeedSequence`` spawning guarantees that).
"""

from __future__ import annotations

import zlib

import numpy as np


def _word(part: str | int) -> int:
    if isinstance(part, (int, np.integer)):
        return int(part) & 0xFFFFFFFF
    return zlib.crc32(str(part).encode("utf-8"))


def seed_sequence(root: int, *path: str | int) -> np.random.SeedSequence:
    """A SeedSequence for ``path`` under the root seed."""
    return np.random.SeedSequence([int(root) & 0xFFFFFFFF, *(_word(p) for p in path)])


def derive(root: int, *path: str | int) -> int:
    """A 31-bit integer seed for ``path`` under ``root`` (fits every library's seed argument)."""
    return int(seed_sequence(root, *path).generate_state(1, np.uint32)[0] & 0x7FFFFFFF)


def generator(root: int, *path: str | int) -> np.random.Generator:
    """A NumPy Generator for ``path`` under ``root``."""
    return np.random.default_rng(seed_sequence(root, *path))


def seed_everything(seed: int) -> None:
    """Seed Python's, NumPy's legacy and torch's global generators from the root seed."""
    import random

    import torch  # here, not at the top: the spec and the CLI import this module without torch

    random.seed(derive(seed, "python"))
    np.random.seed(derive(seed, "numpy"))
    torch.manual_seed(derive(seed, "torch"))
