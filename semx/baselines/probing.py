"""Trying every heading when the map shows no way out."""

from __future__ import annotations

import math

import numpy as np

from semx.baselines.lattice import FORWARD, LEFT, RIGHT
from semx.baselines.ownmap import SeenMap, clearance
from semx.baselines.views import ViewModel
from semx.perception.mapping import OCCUPIED, OccupancyMap


class Prober:
    """Tries a forward move in each heading in turn until one moves: the heading it faces (unless
    ``scores`` says that move was blocked before), then the most open by ``scores`` (the map's
    clearance ahead, :func:`move_clearance`), ties the fewest turns away, turning the short way.

    For a start pose wedged between obstacles, where the map (walls inflated by the body's
    radius) shows no free move although one exists: a blocked try marks nothing here (the
    caller's map marks the cell it hit and the move); a try that moves ends the sweep.
    ``active`` while a sweep is under way; :meth:`next` returns None once every heading was
    tried from here."""

    def __init__(self, view: ViewModel):
        self.view = view
        self.active = False
        self.tried: set[int] = set()
        self.here: tuple[float, float] | None = None
        self.yaw0 = 0.0
        self.scores = np.zeros(view.headings)

    def start(self, x: float, y: float, yaw: float, scores: np.ndarray | None = None) -> None:
        """Start a sweep here; ``scores[k]`` rates heading ``yaw + k · rotation`` (higher first)."""
        self.active, self.tried, self.here, self.yaw0 = True, set(), (x, y), yaw
        self.scores = np.zeros(self.view.headings) if scores is None else np.asarray(scores, float)

    def stop(self) -> None:
        self.active = False

    def next(self, x: float, y: float, yaw: float) -> int | None:
        """The next action of the sweep, or None (moved away, or every heading tried)."""
        if not self.active or self.here is None:
            return None
        if abs(x - self.here[0]) + abs(y - self.here[1]) > 1e-6:
            self.active = False  # a try moved: the sweep is over
            return None
        K = self.view.headings
        k = int(round((yaw - self.yaw0) / self.view.rotation)) % K
        left = [j for j in range(K) if j not in self.tried]
        if not left:
            self.active = False
            return None

        def turns(j: int) -> int:
            return min((j - k) % K, (k - j) % K)

        # the heading it faces first (where its plan was heading), unless that move was blocked
        # before; then the most open
        best = max(left, key=lambda j: (j == 0 and bool(self.scores[0] >= 0), round(float(self.scores[j]), 1), -turns(j)))
        if best == k:
            self.tried.add(k)
            return FORWARD
        return LEFT if (best - k) % K <= (k - best) % K else RIGHT


def move_clearance(m: OccupancyMap, x: float, y: float, yaw0: float, view: ViewModel,
                   visited: set[tuple[int, int]] | None = None) -> np.ndarray:
    """``(K,)``: for each heading ``yaw0 + k · rotation``, the map's clearance (m) at the worse of
    a move's midpoint and end; -0.5 where the move ends on a ``visited`` cell (back where it came
    from: tried after the others), -1 outside the map or where that move was blocked before."""
    clear = clearance(m.state == OCCUPIED, m.p.cell_m)
    blocked: set[tuple[int, int, int]] = getattr(m, "blocked_moves", set())
    here = m.cell(x, y)
    out = np.zeros(view.headings)
    for k in range(view.headings):
        yaw = yaw0 + k * view.rotation
        if blocked and isinstance(m, SeenMap) and (*here, m.heading_index(yaw, view.rotation)) in blocked:
            out[k] = -1.0
            continue
        worst = 10.0
        for f in (0.5, 1.0):
            r, c = m.cell(x + f * view.step_m * math.cos(yaw), y + f * view.step_m * math.sin(yaw))
            if not (0 <= r < m.n and 0 <= c < m.n):
                worst = -1.0
                break
            worst = min(worst, float(clear[r, c]))
        if worst >= 0 and visited and (r, c) in visited and (r, c) != here:
            worst = -0.5
        out[k] = worst
    return out
