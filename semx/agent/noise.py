"""Exploration noise for DDPG: Gaussian or Ornstein–Uhlenbeck, with a linearly decaying scale.

Each noise process owns a NumPy Generator (seeded from the run's root seed by the caller), so
exploration is reproducible and its state can be checkpointed.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class LinearSchedule:
    """``start`` at step 0, moving linearly to ``end`` at ``steps``, then constant (0 steps = ``start``)."""

    def __init__(self, start: float, end: float, steps: int):
        self.start, self.end, self.steps = float(start), float(end), int(steps)

    def __call__(self, step: int) -> float:
        if self.steps <= 0:
            return self.start
        frac = min(max(step, 0) / self.steps, 1.0)
        return self.start + frac * (self.end - self.start)


class GaussianNoise:
    """Independent ``N(0, σ²)`` noise per action dimension."""

    def __init__(self, dim: int, sigma: LinearSchedule, rng: np.random.Generator):
        self.dim, self.sigma, self.rng = int(dim), sigma, rng

    def reset(self) -> None:
        """Nothing to reset: Gaussian noise has no memory across steps."""

    def __call__(self, step: int) -> np.ndarray:
        return self.sigma(step) * self.rng.standard_normal(self.dim)

    def state_dict(self) -> dict[str, Any]:
        return {"rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]


class OUNoise:
    """Ornstein–Uhlenbeck noise ``x ← x + θ(0 − x)dt + σ√dt·N(0,1)`` (Lillicrap et al. 2015).

    ``dt = 1`` makes ``σ`` the per-step scale, as in the DDPG paper's ``θ = 0.15, σ = 0.2``.
    The process restarts at 0 with every episode.
    """

    def __init__(self, dim: int, sigma: LinearSchedule, rng: np.random.Generator, theta: float = 0.15, dt: float = 1.0):
        self.dim, self.sigma, self.rng = int(dim), sigma, rng
        self.theta, self.dt = float(theta), float(dt)
        self.x = np.zeros(self.dim)

    def reset(self) -> None:
        self.x = np.zeros(self.dim)

    def __call__(self, step: int) -> np.ndarray:
        dw = np.sqrt(self.dt) * self.rng.standard_normal(self.dim)
        self.x = self.x - self.theta * self.x * self.dt + self.sigma(step) * dw
        out: np.ndarray = self.x.copy()
        return out

    def state_dict(self) -> dict[str, Any]:
        return {"rng": self.rng.bit_generator.state, "x": [float(v) for v in self.x]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
        self.x = np.asarray(state.get("x", np.zeros(self.dim)), dtype=np.float64)


def make_noise(spec: Any, dim: int, rng: np.random.Generator) -> GaussianNoise | OUNoise:
    """Build the noise a :class:`semx.spec.NoiseSpec` describes."""
    sigma = LinearSchedule(spec.sigma, spec.sigma_final, spec.decay_steps)
    if spec.kind == "ou":
        return OUNoise(dim, sigma, rng, theta=spec.theta)
    return GaussianNoise(dim, sigma, rng)
