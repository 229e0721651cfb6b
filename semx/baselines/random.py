"""``random``: uniform over the four actions, from a generator reseeded every episode."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from pydantic import Field

from semx.config.base import PluginParams
from semx.protocols import Action, PluginContext


class RandomPolicy:
    """Uniform over the actions in ``actions``, reseeded from the episode's seed."""

    class Params(PluginParams):
        query: bool = Field(True, description="Include VLM-Query among the actions drawn (false: the three moves only).")

    privileged: ClassVar[bool] = False

    def __init__(self, params: Params | None = None, ctx: PluginContext | None = None):
        self.params = params or self.Params()
        self.name = "random"
        self.n = len(Action) if self.params.query else len(Action) - 1
        self.rng = np.random.default_rng(0)

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: Any, env: Any) -> Action:
        return Action(int(self.rng.integers(self.n)))
