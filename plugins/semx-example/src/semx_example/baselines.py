"""``wall-follower``: a baseline that keeps a wall on its right (the right-hand rule), from depth alone.

Each step it reads three windows of the depth frame's middle rows: ahead (the centre third of
the columns), and the right-hand sixth. Blocked ahead (nearer than ``clear_m``, or a collision on
the last step): turn left. The right side open (farther than ``open_m``) after a stretch of wall:
turn right, to follow the wall around a corner. Otherwise: move forward.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from pydantic import Field

from semx.protocols import Action, PluginContext, PluginParams


class WallFollowerParams(PluginParams):
    clear_m: float = Field(0.6, gt=0.0, le=10.0, description="Ahead nearer than this is blocked, metres.")
    open_m: float = Field(1.5, gt=0.0, le=20.0, description="The right side farther than this is open, metres.")


class WallFollower:
    Params = WallFollowerParams
    privileged: ClassVar[bool] = False

    def __init__(self, params: WallFollowerParams, ctx: PluginContext):
        self.params = params
        self.name = "wall-follower"
        self._along_wall = 0

    def reset(self, seed: int) -> None:
        self._along_wall = 0

    def __call__(self, obs: Any, env: Any) -> Action:
        frame = env.last_frame
        depth = np.asarray(frame.depth)
        h, w = depth.shape
        band = depth[h // 3: 2 * h // 3]
        ahead = float(np.percentile(band[:, w // 3: 2 * w // 3], 10))
        right = float(np.median(band[:, 5 * w // 6:]))
        if frame.collided or ahead < self.params.clear_m:
            self._along_wall = 0
            return Action.ROTATE_LEFT
        if right > self.params.open_m and self._along_wall >= 2:
            self._along_wall = 0
            return Action.ROTATE_RIGHT
        self._along_wall += 1
        return Action.MOVE_FORWARD
