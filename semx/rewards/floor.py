"""The seen-floor layer (beyond the paper): reward what the coverage metric counts.

The agent keeps its own map of the floor it has seen, built from its depth frames and its pose
(odometry), never from the scene's ground truth: an occupancy grid
(:class:`~semx.perception.mapping.OccupancyMap`, the map the frontier and next-best-view
baselines plan on) whose *seen floor* reaches ``seen_range_m``, by default the coverage metric's 3 m
(``eval.visibility_m``). At step t the term is ``r_floor = N_t / normalizer``, with ``N_t`` the
floor cells seen for the first time this episode. The keypoint layer (``geometric``) rewards
texture, which a turn in place re-images at new pixels; this one rewards floor area, so turning
pays only where it shows floor not seen before, and a move pays by what it reveals.

The map is centred on the first pose of the episode and spans ``extent_m``; floor beyond it is
not counted. A query shows the frame of the step before, so it sees nothing new. The layer counts
all the floor it sees, the metric only the reachable part of it (cells the agent could stand
on, which the agent cannot know): in a ``val`` room after 60 random steps the layer had seen
5.8 m², the metric 5.5 m² of floor of which 2.5 m² reachable (``tests/rewards/test_floor.py``).
"""

from __future__ import annotations

from typing import ClassVar

from pydantic import Field

from semx.config.base import PluginParams
from semx.errors import SemxError
from semx.perception.mapping import OccupancyMap
from semx.protocols import Action, CameraIntrinsics, Frame, LayerOutput, PluginContext, StepContext


class FloorLayer:
    """``r_floor = N_t / normalizer``, ``N_t`` the floor cells of the agent's own map seen first at step t."""

    class Params(PluginParams):
        cell_m: float = Field(0.1, gt=0.0, le=1.0, description="Cell of the agent's floor map, metres (the coverage metric's).")
        seen_range_m: float = Field(
            3.0, gt=0.0, le=100.0,
            description="Floor nearer than this counts as seen, metres (the coverage metric's eval.visibility_m).",
        )
        max_range_m: float = Field(4.0, gt=0.0, le=100.0, description="Depth the map reads for free and occupied cells, metres.")
        extent_m: float = Field(32.0, gt=0.0, le=500.0, description="Side of the square map, centred on the episode's first pose, metres.")
        normalizer: float = Field(
            100.0, gt=0.0, le=1e9,
            description="r_floor = new cells / normalizer (100 cells of 0.1 m: 1 m² of new floor is 1).",
        )

    requires: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, params: FloorLayer.Params, ctx: PluginContext | None = None):
        self.params = params
        self.ctx = ctx or PluginContext()
        self.map: OccupancyMap | None = None
        self._seen = 0

    def reset(self) -> None:
        self.map = None
        self._seen = 0

    def _camera(self, frame: Frame) -> CameraIntrinsics:
        cam = frame.camera or self.ctx.camera
        if cam is None:
            raise SemxError("reward layer 'floor': needs camera intrinsics (Frame.camera or PluginContext.camera); "
                            "neither was given")
        return cam

    def score(self, step: StepContext) -> LayerOutput:
        frame = step.frame
        if self.map is None:
            self.map = OccupancyMap((frame.pose.x, frame.pose.y), self.params)
        if step.action != Action.QUERY:  # a query shows the frame of the step before
            self.map.integrate(frame, self._camera(frame), self.params.seen_range_m)
        seen = int(self.map.seen.sum())
        new, self._seen = seen - self._seen, seen
        cell_m2 = self.params.cell_m ** 2
        return LayerOutput(value=new / self.params.normalizer,
                           metrics={"new_m2": new * cell_m2, "seen_m2": self._seen * cell_m2})
