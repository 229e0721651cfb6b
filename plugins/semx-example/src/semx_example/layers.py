"""``visited-cells``: a reward layer that pays for stepping onto floor cells not visited yet.

r_t = 1 if the agent's position at step t lies in a grid cell of side ``cell_m`` that it has not
occupied before in this episode, else 0. A collided step never enters a new cell.
"""

from __future__ import annotations

import math
from typing import ClassVar

from pydantic import Field

from semx.protocols import LayerOutput, PluginContext, PluginParams, StepContext


class VisitedCellsParams(PluginParams):
    cell_m: float = Field(0.5, gt=0.0, le=10.0, description="Side of a grid cell, metres.")


class VisitedCellsLayer:
    Params = VisitedCellsParams
    requires: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, params: VisitedCellsParams, ctx: PluginContext):
        self.params = params
        self._visited: set[tuple[int, int]] = set()

    def reset(self) -> None:
        self._visited.clear()

    def score(self, step: StepContext) -> LayerOutput:
        pose = step.frame.pose
        cell = (math.floor(pose.x / self.params.cell_m), math.floor(pose.y / self.params.cell_m))
        new = cell not in self._visited
        self._visited.add(cell)
        return LayerOutput(float(new), {"cells": float(len(self._visited))})
