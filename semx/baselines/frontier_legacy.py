"""``frontier(legacy=true)``: the frontier explorer as it was before its repairs, action for
action (a full turn at the start, the nearest frontier by breadth-first path length, steering
towards a waypoint ``lookahead_m`` ahead, endless turning once no frontier is left)."""

from __future__ import annotations

import math

import numpy as np

from semx.baselines.frontier_targets import FrontierTargets
from semx.baselines.ownmap import inflate
from semx.perception.mapping import FREE, OCCUPIED, dilate
from semx.protocols import Action


class LegacyExplorer(FrontierTargets):
    """The legacy explorer's decisions (a base of :class:`~semx.baselines.frontier.FrontierPolicy`)."""

    spin_left: int
    path: list[tuple[int, int]]

    def _plan(self, start: tuple[int, int]) -> tuple[list[tuple[int, int]], tuple[int, int] | None]:
        """Wavefront from ``start`` over safe free cells to the nearest cell by a frontier."""
        m = self.map
        assert m is not None
        cells = self._safe_and_goal(start)
        if cells is None:
            return [], None
        safe, goal = cells
        dist, hit = _wavefront(start, safe, goal)
        if hit is None:
            return [], None
        return _trace_back(dist, hit, m.n), hit

    def _safe_and_goal(self, start: tuple[int, int]) -> tuple[np.ndarray, np.ndarray] | None:
        """The cells safe to stand on (free, off the inflated walls) and the goal cells by a frontier; None if no goal."""
        m = self.map
        assert m is not None
        front = m.frontiers(self.p.min_frontier_cells)
        if not front.any():
            return None
        cells = max(0, int(round(self.p.robot_radius_m / self.p.cell_m)))
        safe = (m.state == FREE) & ~inflate(m.state == OCCUPIED, cells)
        safe[start] = True
        goal = self._goal_cells(start, safe, front)
        return None if goal is None else (safe, goal)

    def _decide(self, x: float, y: float, yaw: float) -> Action:
        m = self.map
        assert m is not None
        if self.spin_left > 0:
            self.spin_left -= 1
            return Action.ROTATE_LEFT
        if self.look_heading is not None:
            turn = self._turn_towards(yaw, self.look_heading)
            if turn is not None:
                return turn
            self.look_heading = None
            if self.looked_at is not None:  # looked from there: do not come back for it
                self._ignore_around(self.looked_at)
                self.looked_at = None
        start = m.cell(x, y)
        path, target = self._plan(start)
        if target is not None and self.target is not None and math.dist(target, self.target) <= 3:
            self.pursuit += 1
        else:
            self.pursuit = 0
        if self.pursuit > self.p.give_up_steps and target is not None:
            self._ignore_around(target)  # unreachable in practice (blocked, or unseeable floor)
            self.pursuit = 0
            path, target = self._plan(start)
        if target is None and m.ignored.any():
            m.ignored[:] = False  # everything left was given up on once: try those again
            path, target = self._plan(start)
        self.path, self.target = path, target
        if target is None:
            return Action.ROTATE_LEFT  # nothing left to explore: keep looking around
        return self._towards(target, path, x, y, yaw)

    def _towards(self, target: tuple[int, int], path: list[tuple[int, int]], x: float, y: float,
                 yaw: float) -> Action:
        """At ``target``: the turn to look beyond it; else a step along ``path``, towards the
        point ``lookahead_m`` ahead."""
        m = self.map
        assert m is not None
        tx, ty = m.centre(target)
        if math.hypot(tx - x, ty - y) <= self.p.arrive_m + self.p.cell_m:
            self.look_heading = self._unknown_heading(target, x, y)
            self.looked_at = target
            turn = self._turn_towards(yaw, self.look_heading)
            if turn is not None:
                return turn
            self._ignore_around(target)
            self.looked_at = None
        k = max(1, int(round(self.p.lookahead_m / self.p.cell_m)))
        wx, wy = m.centre(path[min(k, len(path) - 1)])
        turn = self._turn_towards(yaw, math.atan2(wy - y, wx - x))
        return turn if turn is not None else Action.MOVE_FORWARD


def _wavefront(start: tuple[int, int], safe: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, tuple[int, int] | None]:
    """Breadth-first levels from ``start`` over ``safe`` cells (-1: not reached) until a level
    touches ``goal``; the goal cell of that level nearest to ``start``, or None."""
    rr, cc = start
    dist = np.full(safe.shape, -1, dtype=np.int32)
    dist[start] = 0
    wave = np.zeros_like(safe)
    wave[start] = True
    reached = wave.copy()
    level = 0
    while True:
        level += 1
        nxt = dilate(wave) & safe & ~reached
        if not nxt.any():
            return dist, None
        dist[nxt] = level
        reached |= nxt
        g = nxt & goal
        if g.any():
            cand = np.argwhere(g)
            d2 = (cand[:, 0] - rr) ** 2 + (cand[:, 1] - cc) ** 2
            r, c = cand[int(np.argmin(d2))]
            return dist, (int(r), int(c))
        wave = nxt


def _trace_back(dist: np.ndarray, hit: tuple[int, int], n: int) -> list[tuple[int, int]]:
    """The path from the start (level 0) to ``hit``, stepping down one level at a time, straight moves preferred."""
    path = [hit]
    cur = hit
    while dist[cur] > 0:
        r, c = cur
        best = None
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                q = (r + dr, c + dc)
                if (dr or dc) and 0 <= q[0] < n and 0 <= q[1] < n and dist[q] == dist[cur] - 1:
                    # prefer straight moves for a smoother path
                    if best is None or (dr == 0 or dc == 0):
                        best = q
        assert best is not None
        cur = best
        path.append(cur)
    path.reverse()
    return path
