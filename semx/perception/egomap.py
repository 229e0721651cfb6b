"""What the agent remembers of the episode, as a few numbers around its heading (``env.observe_map``).

The paper's state is one depth frame, so a deterministic policy cannot tell a corridor it has
already walked from a new one, and loops. This module gives the state a memory built only from
what the agent itself sensed (its depth frames and its odometry pose, exactly what the frontier
baseline uses; never the scene's ground truth):

* an :class:`~semx.perception.mapping.OccupancyMap` of the episode, integrated from every depth frame, with
  the cell in front marked occupied whenever a move is blocked;
* around the agent, within ``radius_m``, eight sectors of 45° in the agent's own frame (sector 0
  straight ahead, then counter-clockwise: ahead-left, left, …, ahead-right). Per sector:

  - ``frontier``: frontier cells (seen floor next to floor not yet seen) in the sector,
    ``min(1, n / frontier_norm)``: where unexplored floor begins;
  - ``clear``: the distance to the nearest occupied cell in the sector over ``radius_m``
    (1 when none): remembered obstacles, including low ones below the depth band and the ones
    that blocked a move;

* ``visits``: how often the agent has stood in its current cell, ``min(1, (n − 1) / 4)``.

So the observation grows by ``2 · 8 + 1 = 17`` values (:data:`EGOMAP_SIZE`), all in ``[0, 1]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from semx.perception.mapping import FREE, OCCUPIED, OccupancyMap, dilate, integrate_step
from semx.protocols import CameraIntrinsics, Frame, Pose

SECTORS = 8
#: values appended to the observation by ``env.observe_map``
EGOMAP_SIZE = 2 * SECTORS + 1


@dataclass
class EgoMapParams:
    cell_m: float = 0.1
    extent_m: float = 24.0  # side of the square map, centred on the start pose
    max_range_m: float = 4.0  # depth used for mapping
    radius_m: float = 3.0  # features look this far around the agent
    frontier_norm: float = 20.0  # frontier cells in a sector at which its value saturates
    body_m: float = 0.2  # robot radius: a blocked move marks the cell this far + half a step ahead


class EgoMap:
    """The agent's own map of the episode and its sector features (see the module doc)."""

    def __init__(self, camera: CameraIntrinsics, step_size_m: float, params: EgoMapParams | None = None):
        self.camera = camera
        self.step_size_m = float(step_size_m)
        self.p = params or EgoMapParams()
        k = int(math.ceil(self.p.radius_m / self.p.cell_m))
        self.k = k
        off = np.arange(-k, k + 1)
        dr, dc = np.meshgrid(off, off, indexing="ij")  # rows are y, columns are x
        self._dist = np.hypot(dr, dc) * self.p.cell_m
        self._angle = np.arctan2(dr, dc)
        self._inside = (self._dist <= self.p.radius_m) & (self._dist > 0)
        self.map: OccupancyMap | None = None
        self.visits: np.ndarray | None = None

    def reset(self, frame: Frame) -> np.ndarray:
        self.map = OccupancyMap((frame.pose.x, frame.pose.y), self.p)
        self.visits = np.zeros((self.map.n, self.map.n), dtype=np.int32)
        return self.update(frame, moved=True)

    def update(self, frame: Frame, *, moved: bool = True, collided: bool = False) -> np.ndarray:
        """Integrate a step's frame (``moved=False``: the frame of the step before, e.g. a query)."""
        m = self.map
        assert m is not None and self.visits is not None, "EgoMap.reset() first"
        pose = frame.pose
        integrate_step(m, frame, self.camera, ahead_m=self.p.body_m + 0.5 * self.step_size_m, moved=moved,
                       collided=collided)
        r, c = m.cell(pose.x, pose.y)
        if moved and 0 <= r < m.n and 0 <= c < m.n:
            self.visits[r, c] += 1
        return self.features(pose)

    def features(self, pose: Pose) -> np.ndarray:
        m = self.map
        assert m is not None and self.visits is not None
        k, n = self.k, m.n
        r, c = m.cell(pose.x, pose.y)
        out = np.ones(EGOMAP_SIZE, dtype=np.float32)
        out[:SECTORS] = 0.0
        # a window of radius k (+1 for the frontier test) around the agent, padded at the map edge
        lo_r, hi_r, lo_c, hi_c = r - k - 1, r + k + 2, c - k - 1, c + k + 2
        if hi_r <= 0 or hi_c <= 0 or lo_r >= n or lo_c >= n:
            return out
        state = np.full((2 * k + 3, 2 * k + 3), FREE, dtype=np.uint8)
        seen = np.ones_like(state, dtype=bool)  # outside the map: treated as seen, never a frontier
        sr, sc = slice(max(lo_r, 0), min(hi_r, n)), slice(max(lo_c, 0), min(hi_c, n))
        dr, dc = slice(sr.start - lo_r, sr.stop - lo_r), slice(sc.start - lo_c, sc.stop - lo_c)
        state[dr, dc] = m.state[sr, sc]
        seen[dr, dc] = m.seen[sr, sc]
        free = seen & (state == FREE)
        unknown = ~seen & (state != OCCUPIED)
        front = (free & dilate(unknown, eight=False))[1:-1, 1:-1]
        occ = (state == OCCUPIED)[1:-1, 1:-1]
        rel = (self._angle - pose.yaw + math.pi / SECTORS) % (2 * math.pi)
        sector = np.minimum((rel / (2 * math.pi / SECTORS)).astype(np.intp), SECTORS - 1)
        inside = self._inside
        f = front & inside
        counts = np.bincount(sector[f], minlength=SECTORS)
        out[:SECTORS] = np.minimum(1.0, counts / self.p.frontier_norm)
        o = occ & inside
        if o.any():
            nearest = np.full(SECTORS, self.p.radius_m)
            np.minimum.at(nearest, sector[o], self._dist[o])
            out[SECTORS:2 * SECTORS] = nearest / self.p.radius_m
        if 0 <= r < n and 0 <= c < n:
            out[-1] = min(1.0, max(0, int(self.visits[r, c]) - 1) / 4.0)
        else:
            out[-1] = 0.0
        return out
