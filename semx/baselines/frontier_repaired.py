"""The repaired frontier explorer's decisions: the start turn while a turn still shows unknown
floor, the frontier cheapest in actions by a search over the action lattice, the look beyond a
frontier reached, and the ways out when stuck (see :mod:`semx.baselines.frontier`)."""

from __future__ import annotations

import math

import numpy as np

from semx.baselines.frontier_targets import FrontierTargets
from semx.baselines.lattice import Lattice, far_state, lattice_search
from semx.baselines.ownmap import SeenMap, move_is_safe, safe_cells
from semx.baselines.probing import Prober, move_clearance
from semx.baselines.views import ViewModel, view_gain
from semx.perception.mapping import OCCUPIED
from semx.protocols import Action


class RepairedExplorer(FrontierTargets):
    """The repaired explorer (a base of :class:`~semx.baselines.frontier.FrontierPolicy`)."""

    view: ViewModel
    prober: Prober
    rng: np.random.Generator
    plan: list[int]
    wandering: bool
    still: int
    spun: int
    spin_dir: int
    spin_left: int
    started: bool
    unmoved: int
    visited: set[tuple[int, int]]

    def heading_gains(self, x: float, y: float, yaw: float) -> np.ndarray:
        """Expected new floor (m²) in view from here for each heading ``yaw + k · rotation``
        (own map: unseen passable floor counts 1, unknown cells 1, occupied cells occlude)."""
        m = self.map
        assert m is not None
        weight = np.where(m.seen | (m.state == OCCUPIED), 0.0, 1.0)
        return np.asarray(view_gain(weight, m.state == OCCUPIED, m.origin, self.p.cell_m,
                                    np.array([[x, y]]), self.view, yaw)[0])

    def _start_turn(self, x: float, y: float, yaw: float) -> Action | None:
        K = self.view.headings
        mode = self.p.start_turn
        if mode == "none":
            return None
        if mode == "full":
            if self.spun < self.spin_left:
                self.spun += 1
                return Action.ROTATE_LEFT
            return None
        left = K - 1 - self.spun  # headings not yet faced
        if left <= 0:
            return None
        g = self.heading_gains(x, y, yaw)
        if self.spin_dir == 0:  # turn first towards the side with more to see
            half = K // 2
            lsum = float(g[1:half].sum())
            rsum = float(g[[(-j) % K for j in range(1, half)]].sum())
            self.spin_dir = 1 if lsum >= rsum else -1
        ks = [(self.spin_dir * j) % K for j in range(1, left + 1)]
        if float(g[ks].max()) < self.p.start_gain_m2:
            return None
        self.spun += 1
        return Action.ROTATE_LEFT if self.spin_dir > 0 else Action.ROTATE_RIGHT

    def _search(self, safe: np.ndarray, x: float, y: float, yaw: float, goal: np.ndarray | None,
                horizon: int) -> Lattice:
        m = self.map
        assert m is not None
        blocked = m.blocked_mask(yaw, self.view.rotation) if isinstance(m, SeenMap) else None
        return lattice_search(safe, m.origin, self.p.cell_m, (x, y, yaw), self.view,
                              turn_cost=self.p.turn_cost, max_steps=horizon, goal=goal, blocked=blocked)

    def _decide_repaired(self, x: float, y: float, yaw: float, blocked: bool) -> Action:
        m = self.map
        assert m is not None
        if not self.started:
            turn = self._start_turn(x, y, yaw)
            if turn is not None:
                return turn
            self.started = True
        if blocked:
            self.plan = []
        probe = self._probe(x, y, yaw)
        if probe is not None:
            return probe
        if self.still >= self.p.stuck_steps:  # neither moving nor seeing anything new: give up
            self._give_up()
        turn = self._look(x, y, yaw, blocked)
        if turn is not None:
            return turn
        start = m.cell(x, y)
        safe = safe_cells(m, self.p.robot_radius_m + 0.5 * self.p.cell_m, near=(x, y), near_m=0.35,
                          near_clearance_m=self.p.cell_m)
        goal = self._goal_cells(start, safe)
        if self.plan and self.target is not None:
            valid = self.wandering or (goal is not None and bool(goal[self.target]))
            nxt = self.plan[0]
            if valid and (nxt != int(Action.MOVE_FORWARD) or move_is_safe(m, safe, x, y, yaw, self.step_size_m)):
                self.pursuit += 1
                if self.pursuit <= self.p.give_up_steps:
                    return Action(self.plan.pop(0))
                if not self.wandering:
                    self._ignore_around(self.target)  # unreachable in practice
                    goal = self._goal_cells(start, safe)
            self.plan, self.target, self.wandering = [], None, False
        return self._new_plan(safe, start, goal, x, y, yaw)

    def _probe(self, x: float, y: float, yaw: float, start: bool = False) -> Action | None:
        """The next try of a sweep over the headings (started here when ``start``, or after
        ``probe_steps`` steps without moving); None when there is none to make."""
        if not self.prober.active and (start or (self.unmoved >= self.p.probe_steps and self.still >= 3)):
            assert self.map is not None
            self.prober.start(x, y, yaw, move_clearance(self.map, x, y, yaw, self.view, self.visited))
            self.plan, self.target, self.look_heading, self.looked_at = [], None, None, None
        if not self.prober.active:
            return None
        a = self.prober.next(x, y, yaw)
        if a is None:
            self.unmoved = 0
            return None
        return Action(a)

    def _give_up(self) -> None:
        """Drop the target (and the frontier around it) that neither moved it nor showed floor."""
        for rc in (self.target, self.looked_at):
            if rc is not None and not self.wandering:
                self._ignore_around(rc)
        self.plan, self.target, self.look_heading, self.looked_at = [], None, None, None
        self.wandering = False
        self.still = 0

    def _look(self, x: float, y: float, yaw: float, blocked: bool) -> Action | None:
        """The turn towards the unseen side of a frontier it has reached, while one is due."""
        m = self.map
        assert m is not None
        if self.look_heading is not None:
            turn = self._turn_towards(yaw, self.look_heading)
            if turn is not None:
                return turn
            self.look_heading = None
            if self.looked_at is not None:
                self._ignore_around(self.looked_at)
                self.looked_at = None
        if self.target is not None and not self.plan and not blocked:  # the plan has played out
            tx, ty = m.centre(self.target)
            if not self.wandering and math.hypot(tx - x, ty - y) <= self.p.arrive_m + self.p.cell_m:
                self.look_heading = self._unknown_heading(self.target, x, y)
                self.looked_at = self.target
                self.target = None
                turn = self._turn_towards(yaw, self.look_heading)
                if turn is not None:
                    return turn
                self.look_heading = None
                self._ignore_around(self.looked_at)
                self.looked_at = None
            self.target, self.wandering = None, False
        return None

    def _new_plan(self, safe: np.ndarray, start: tuple[int, int], goal: np.ndarray | None,
                  x: float, y: float, yaw: float) -> Action:
        """Plan to the frontier cheapest in actions; with none left, to a far reachable cell."""
        m = self.map
        assert m is not None
        horizon = 200
        lat: Lattice | None = self._search(safe, x, y, yaw, goal, horizon) if goal is not None else None
        if (lat is None or lat.goal_index < 0) and m.ignored.any():
            m.ignored[:] = False  # everything left was given up on once: try those again
            goal = self._goal_cells(start, safe)
            lat = self._search(safe, x, y, yaw, goal, horizon) if goal is not None else None
        if lat is not None and lat.goal_index >= 0:
            i = lat.goal_index
            self.target, self.wandering = (int(lat.rc[i, 0]), int(lat.rc[i, 1])), False
        else:  # no frontier left: walk somewhere far rather than turning on the spot
            lat = self._search(safe, x, y, yaw, None, 2 * self.p.wander_steps)
            far = far_state(lat, x, y, self.p.wander_steps, self.p.cell_m, self.rng)
            if far is None:  # its map shows no free move: try every heading
                return self._probe(x, y, yaw, start=True) or Action.ROTATE_LEFT
            i = far
            self.target, self.wandering = (int(lat.rc[i, 0]), int(lat.rc[i, 1])), True
        self.plan = lat.actions_to(i)
        self.pursuit = 0
        if not self.plan:
            return Action.ROTATE_LEFT
        return Action(self.plan.pop(0))
