"""What both frontier explorers (the repaired one and ``legacy``) do with frontier cells: the
goal cells by a frontier, the turn towards the unseen side of one reached, and the frontier
given up on (:class:`FrontierTargets`, a base of :class:`~semx.baselines.frontier.FrontierPolicy`)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from semx.perception.mapping import OccupancyMap
from semx.baselines.ownmap import inflate
from semx.protocols import Action
from semx.scenes.base import wrap_angle

if TYPE_CHECKING:
    from semx.baselines.frontier import FrontierParams


class FrontierTargets:
    """The frontier explorer's state and its frontier helpers (see the module doc)."""

    p: FrontierParams
    map: OccupancyMap | None
    rotation: float
    step_size_m: float
    look_heading: float | None
    looked_at: tuple[int, int] | None
    target: tuple[int, int] | None
    pursuit: int

    def _goal_cells(self, start: tuple[int, int], safe: np.ndarray, front: np.ndarray | None = None
                    ) -> np.ndarray | None:
        """The ``safe`` cells by a frontier (``front``, else the map's; the walls' inflated margin
        counted), but not those within ``arrive_m`` of ``start`` (they would be "reached" without
        moving); None if none."""
        m = self.map
        assert m is not None
        if front is None:
            front = m.frontiers(self.p.min_frontier_cells)
        if not front.any():
            return None
        # a frontier by a wall lies inside the inflated margin: stand as close as is safe
        near_front = inflate(front, max(0, int(round(self.p.robot_radius_m / self.p.cell_m))) + 1)
        goal = near_front & safe
        rr, cc = start
        k = max(1, int(self.p.arrive_m / self.p.cell_m))
        goal[max(0, rr - k): rr + k + 1, max(0, cc - k): cc + k + 1] = False
        return goal if goal.any() else None

    def _turn_towards(self, yaw: float, heading: float) -> Action | None:
        err = wrap_angle(heading - yaw)
        if abs(err) <= self.rotation / 2:
            return None
        return Action.ROTATE_LEFT if err > 0 else Action.ROTATE_RIGHT

    def _ignore_around(self, rc: tuple[int, int]) -> None:
        m = self.map
        assert m is not None
        k = max(1, int(round(self.p.ignore_m / self.p.cell_m)))
        r, c = rc
        m.ignored[max(0, r - k): r + k + 1, max(0, c - k): c + k + 1] = True

    def _unknown_heading(self, target: tuple[int, int], x: float, y: float) -> float:
        """Heading from the agent to the centroid of the unknown cells around ``target``."""
        m = self.map
        assert m is not None
        r, c = target
        k = max(2, int(round(1.0 / self.p.cell_m)))
        win = ~m.seen[max(0, r - k) : r + k + 1, max(0, c - k) : c + k + 1]
        if not win.any():
            tx, ty = m.centre(target)
            return math.atan2(ty - y, tx - x)
        rs, cs = np.nonzero(win)
        ux, uy = m.centre((int(rs.mean()) + max(0, r - k), int(cs.mean()) + max(0, c - k)))
        return math.atan2(uy - y, ux - x)
