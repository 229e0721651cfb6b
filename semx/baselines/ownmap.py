"""The agent's own map: an occupancy grid whose seen floor is what the coverage metric counts,
the moves it found blocked, and the cells safe to plan through.

* :class:`SeenMap`: :class:`~semx.perception.mapping.OccupancyMap` whose passable/occupied cells
  come from depth out to ``max_range_m`` but whose *seen floor* stops at ``seen_range_m`` (the
  coverage radius), so that the map calls seen exactly what coverage counts.
* :func:`safe_cells`: the known-free cells clear of every occupied one by a margin.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from semx.perception.mapping import FREE, OCCUPIED, OccupancyMap, dilate
from semx.protocols import CameraIntrinsics, Frame


class SeenMap(OccupancyMap):
    """An occupancy grid (free and occupied out to ``max_range_m``) whose seen floor stops at
    ``seen_range``, the radius the coverage metric counts. ``seen_count`` counts seen cells."""

    def __init__(self, centre: tuple[float, float], params: Any, seen_range: float):
        super().__init__(centre, params)
        self.seen_range = float(seen_range)
        self.seen_count = 0
        #: (row, col, heading) of moves that were blocked; a heading is counted in turns from
        #: ``base_yaw``, the first pose's (the agent only ever faces base_yaw + whole turns)
        self.blocked_moves: set[tuple[int, int, int]] = set()
        self.base_yaw: float | None = None

    def heading_index(self, yaw: float, rotation: float) -> int:
        if self.base_yaw is None:
            self.base_yaw = yaw
        return int(round((yaw - self.base_yaw) / rotation)) % max(1, int(round(2 * math.pi / rotation)))

    def mark_move_blocked(self, x: float, y: float, yaw: float, rotation: float) -> None:
        """A move from (x, y) along ``yaw`` was blocked: no plan makes that move from that cell
        again (the obstacle may be one the camera cannot see, below it in the blind zone)."""
        r, c = self.cell(x, y)
        self.blocked_moves.add((r, c, self.heading_index(yaw, rotation)))

    def blocked_mask(self, yaw: float, rotation: float) -> np.ndarray | None:
        """The blocked moves as a mask over :func:`lattice_search`'s states for a search that
        starts facing ``yaw`` (its heading 0), or None when there are none."""
        if not self.blocked_moves:
            return None
        K = max(1, int(round(2 * math.pi / rotation)))
        offset = self.heading_index(yaw, rotation)
        mask = np.zeros(self.n * self.n * K, dtype=bool)
        for r, c, k in self.blocked_moves:
            if 0 <= r < self.n and 0 <= c < self.n:
                mask[(r * self.n + c) * K + (k - offset) % K] = True
        return mask

    def integrate(self, frame: Frame, camera: CameraIntrinsics, seen_range_m: float | None = None) -> None:
        """:meth:`OccupancyMap.integrate` with the seen floor out to ``seen_range`` (unless told
        otherwise), and the seen cells counted."""
        super().integrate(frame, camera, self.seen_range if seen_range_m is None else seen_range_m)
        self.seen_count = int(self.seen.sum())


def inflate(mask: np.ndarray, cells: int) -> np.ndarray:
    """``mask`` grown by ``cells`` cells (8-connected)."""
    out = mask
    for _ in range(max(0, cells)):
        out = dilate(out)
    return out


def clearance(occupied: np.ndarray, cell_m: float) -> np.ndarray:
    """Distance (m) from each cell's centre to the nearest occupied cell's centre."""
    import cv2

    if not occupied.any():
        return np.full(occupied.shape, np.inf)
    d = cv2.distanceTransform((~occupied).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.asarray(d, dtype=np.float64) * cell_m


def safe_cells(
    m: OccupancyMap,
    radius_m: float,
    *,
    near: tuple[float, float] | None = None,
    near_m: float = 0.0,
    near_clearance_m: float = 0.0,
) -> np.ndarray:
    """Known-free cells whose centre lies more than ``radius_m`` from every occupied cell's
    centre. Within ``near_m`` of ``near`` (the agent) the free cells with more than
    ``near_clearance_m`` count too, so that an agent that stands closer to a wall than the
    margin can still move away from it (a blocked move marks the cell it hit occupied); only
    while the agent's own cell is not safe."""
    free = m.state == FREE
    clear = clearance(m.state == OCCUPIED, m.p.cell_m)
    out: np.ndarray = free & (clear > radius_m)
    if near is not None and near_m > 0:
        r, c = m.cell(*near)
        if 0 <= r < m.n and 0 <= c < m.n and out[r, c]:
            return out
        k = int(math.ceil(near_m / m.p.cell_m))
        r0, r1, c0, c1 = max(0, r - k), min(m.n, r + k + 1), max(0, c - k), min(m.n, c + k + 1)
        rr, cc = np.mgrid[r0:r1, c0:c1]
        close = np.hypot(rr - r, cc - c) * m.p.cell_m <= near_m
        out[r0:r1, c0:c1] |= close & free[r0:r1, c0:c1] & (clear[r0:r1, c0:c1] > near_clearance_m)
    return out


def move_is_safe(m: OccupancyMap, safe: np.ndarray, x: float, y: float, yaw: float, step_m: float) -> bool:
    """Whether a move of ``step_m`` from (x, y) along ``yaw`` ends, and passes its midpoint, on
    ``safe`` cells of ``m``."""
    for f in (0.5, 1.0):
        r, c = m.cell(x + f * step_m * math.cos(yaw), y + f * step_m * math.sin(yaw))
        if not (0 <= r < m.n and 0 <= c < m.n and safe[r, c]):
            return False
    return True
