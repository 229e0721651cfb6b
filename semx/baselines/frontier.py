"""``frontier``: the classic frontier-based explorer of Yamauchi (1997), adapted to the four
discrete actions. It reads the env's ``last_frame`` (depth, pose, camera) and never its ground
truth.

1. It keeps its *own* grids, centred on the start pose and built only from its depth frames by
   ray casting along image columns (:mod:`semx.perception.mapping`): *passable* cells (swept by a ray
   before its first obstacle, out to ``max_range_m``), *occupied* cells (the first obstacle, and
   the cell in front whenever a move is blocked) and *seen* floor (floor pixels in view within
   the coverage radius, ``visibility_m`` of the context, as coverage counts it).
2. A *frontier* is a seen floor cell with an unseen 4-neighbour (the blind zone at the agent's
   feet counts as unseen); frontier cells are grouped into 8-connected regions and regions
   smaller than ``min_frontier_cells`` are ignored.
3. Its target is the frontier cell cheapest to reach in *actions*: a search over the agent's
   own action lattice (cell × heading, :func:`semx.baselines.planning.lattice_search`) over
   passable cells at least ``robot_radius_m`` from any occupied cell, where a move costs 1 and a
   turn ``turn_cost``. It then plays that search's actions, and plans again when the target
   stops being a frontier, the next move would enter an unsafe cell or a move is blocked.
4. It starts by turning only while a turn still shows unknown floor (``start_turn: auto``: the
   turn stops once the remaining headings would add less than ``start_gain_m2``; with a 106°
   view that is at most 9 turns rather than 12); on reaching a frontier it turns to look at the
   unseen cells beyond it, and that frontier is not chosen again (nor one pursued for
   ``give_up_steps`` steps: floor under furniture can never be seen).
5. Stuck: after ``stuck_steps`` steps without moving and without new seen floor it gives up its
   target (and the frontier around it) and plans again; with no frontier left it retries the
   given-up ones once, then walks to a far reachable cell rather than turning on the spot.
   Where its map shows no free move (a start wedged between obstacles), or after
   ``probe_steps`` steps without moving, it tries a move in every heading in turn, the most
   open by its map first; a blocked move is never planned again.

``legacy: true`` is the frontier explorer as it was before these repairs, action for action: a
full turn at the start, seen floor mapped out to ``max_range_m`` (4 m, while coverage counts
3 m), the nearest frontier by breadth-first path length alone, steering towards a waypoint
``lookahead_m`` ahead, and endless turning on the spot once no frontier is left.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from semx.baselines.planning import (
    Prober,
    move_clearance,
    SeenMap,
    ViewModel,
    lattice_search,
    safe_cells,
    view_gain,
)
from semx.errors import SemxError
from semx.scenes.base import wrap_angle
from semx.perception.mapping import FREE, OCCUPIED, UNKNOWN, OccupancyMap, dilate as _dilate  # noqa: F401 (re-exported)
from semx.protocols import Action, CameraIntrinsics, Frame, PluginContext


class FrontierParams(BaseModel):
    """Tuning of the frontier explorer (``docs/evaluation.md``, baselines)."""

    model_config = ConfigDict(extra="forbid")

    cell_m: float = Field(0.1, gt=0.0, le=1.0, description="Cell size of its own map, metres.")
    extent_m: float = Field(32.0, gt=0.0, le=500.0, description="Side of its square map, centred on the start pose, metres.")
    max_range_m: float = Field(4.0, gt=0.0, le=100.0, description="Depth used for mapping, metres.")
    robot_radius_m: float = Field(0.2, ge=0.0, le=2.0, description="Walls are inflated by this much when planning, metres.")
    lookahead_m: float = Field(0.5, gt=0.0, le=10.0, description="It steers towards the path point this far ahead, metres.")
    min_frontier_cells: int = Field(3, ge=1, le=10_000, description="Frontier regions smaller than this are ignored, cells.")
    arrive_m: float = Field(0.3, gt=0.0, le=10.0, description="A target this near counts as reached, metres.")
    ignore_m: float = Field(0.4, ge=0.0, le=10.0, description="Frontier this near a target looked at (or given up) is not chosen again, metres.")
    give_up_steps: int = Field(40, ge=1, le=100_000, description="A target pursued this many steps is given up.")
    legacy: bool = Field(False, description="The explorer as it was before its repairs, action for action (full start turn, seen floor to max_range_m, nearest frontier by path length, no stuck escape); the options below are then ignored.")
    seen_range_m: float | None = Field(None, gt=0.0, le=100.0, description="Radius of its seen-floor map, metres; null: the coverage metric's visibility_m.")
    turn_cost: float = Field(1.0, ge=0.0, le=10.0, description="Cost of one turn in moves when it picks a target (1: every action counts alike).")
    start_turn: Literal["auto", "full", "none"] = Field("auto", description="At the start: auto turns while a turn still shows unknown floor, full turns once round, none does not turn.")
    start_gain_m2: float = Field(0.25, ge=0.0, le=100.0, description="auto start turn: stop once the headings left would show less new floor than this, m² (unknown cells counted as floor).")
    stuck_steps: int = Field(6, ge=1, le=10_000, description="Steps without moving and without new seen floor after which it gives up its target and plans again.")
    wander_steps: int = Field(12, ge=1, le=1000, description="With no frontier left it walks to a reachable cell about this many actions away rather than turning on the spot.")
    probe_steps: int = Field(12, ge=1, le=10_000, description="After this many steps without moving (the last 3 without new seen floor), or when its map shows no free move, it tries a move in every heading in turn.")


class FrontierPolicy:
    """Yamauchi-style frontier exploration on the agent's own occupancy grid."""

    Params: ClassVar[type[BaseModel]] = FrontierParams
    privileged: ClassVar[bool] = False

    def __init__(self, params: FrontierParams | None = None, ctx: PluginContext | None = None):
        extras = ctx.extras if ctx is not None else {}
        self.name = "frontier"
        self.step_size_m = float(extras.get("step_size_m", 0.25))
        self.rotation = math.radians(float(extras.get("rotation_deg", 30.0)))
        self.camera: CameraIntrinsics | None = ctx.camera if ctx is not None else None
        self.p = params or FrontierParams()
        self.seen_range = float(self.p.seen_range_m or extras.get("visibility_m", 3.0))
        self.view = ViewModel.from_context(self.camera, extras, radius_m=self.seen_range)
        self.map: OccupancyMap | None = None
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.map = None
        self.spin_left = int(math.ceil(2 * math.pi / self.rotation))
        self.look_heading: float | None = None
        self.last_action: Action | None = None
        self.last_pose: tuple[float, float, float] | None = None
        self.path: list[tuple[int, int]] = []
        self.target: tuple[int, int] | None = None
        self.looked_at: tuple[int, int] | None = None
        self.pursuit = 0  # steps spent on the current target
        # the repaired explorer's state
        self.rng = np.random.default_rng(seed)
        self.plan: list[int] = []  # actions left to reach the target
        self.wandering = False  # the target is a far cell, not a frontier
        self.still = 0  # steps in a row without moving or new seen floor
        self.last_seen = 0
        self.spun = 0  # turns of the start turn so far
        self.spin_dir = 0
        self.started = False  # the start turn is over
        self.unmoved = 0  # steps in a row without moving
        self.visited: set[tuple[int, int]] = set()  # cells it has stood on
        self.prober = Prober(self.view)

    # -- planning -------------------------------------------------------------------------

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
        occ = m.state == OCCUPIED
        inflate = max(0, int(round(self.p.robot_radius_m / self.p.cell_m)))
        near_occ = occ
        for _ in range(inflate):
            near_occ = _dilate(near_occ)
        safe = (m.state == FREE) & ~near_occ
        safe[start] = True
        # a frontier by a wall lies inside the inflated margin: stand as close as is safe
        near_front = front
        for _ in range(inflate + 1):
            near_front = _dilate(near_front)
        goal = near_front & safe
        # ignore the frontier right under the agent: it would be "reached" without moving
        rr, cc = start
        k = max(1, int(self.p.arrive_m / self.p.cell_m))
        goal[max(0, rr - k) : rr + k + 1, max(0, cc - k) : cc + k + 1] = False
        if not goal.any():
            return None
        return safe, goal

    def _turn_towards(self, yaw: float, heading: float) -> Action | None:
        err = wrap_angle(heading - yaw)
        if abs(err) <= self.rotation / 2:
            return None
        return Action.ROTATE_LEFT if err > 0 else Action.ROTATE_RIGHT

    # -- acting ---------------------------------------------------------------------------

    def __call__(self, obs: Any, env: Any) -> Action:
        frame: Frame = env.last_frame
        camera = frame.camera or self.camera
        if camera is None:
            raise SemxError("frontier: the frame carries no camera intrinsics")
        pose = frame.pose
        if self.map is None:
            self.map = (OccupancyMap((pose.x, pose.y), self.p) if self.p.legacy
                        else SeenMap((pose.x, pose.y), self.p, self.seen_range))
        moved = self.last_pose is not None and (
            abs(self.last_pose[0] - pose.x) + abs(self.last_pose[1] - pose.y) > 1e-6
        )
        blocked = self.last_action == Action.MOVE_FORWARD and (frame.collided or not moved)
        if blocked:
            ahead = self.p.robot_radius_m + 0.5 * self.step_size_m
            self.map.mark_blocked(pose.x + ahead * math.cos(pose.yaw), pose.y + ahead * math.sin(pose.yaw))
            if isinstance(self.map, SeenMap):
                self.map.mark_move_blocked(pose.x, pose.y, pose.yaw, self.view.rotation)
        self.map.integrate(frame, camera)
        if self.p.legacy:
            action = self._decide(pose.x, pose.y, pose.yaw)
        else:
            seen = int(self.map.seen_count) if isinstance(self.map, SeenMap) else 0
            self.still = 0 if (moved or seen > self.last_seen) else self.still + 1
            self.unmoved = 0 if moved else self.unmoved + 1
            self.visited.add(self.map.cell(pose.x, pose.y))
            self.last_seen = seen
            action = self._decide_repaired(pose.x, pose.y, pose.yaw, blocked)
        self.last_action, self.last_pose = action, (pose.x, pose.y, pose.yaw)
        return action

    # -- the repaired explorer --------------------------------------------------------------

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

    def _goal_cells(self, start: tuple[int, int], safe: np.ndarray) -> np.ndarray | None:
        m = self.map
        assert m is not None
        front = m.frontiers(self.p.min_frontier_cells)
        if not front.any():
            return None
        inflate = max(0, int(round(self.p.robot_radius_m / self.p.cell_m)))
        near_front = front
        for _ in range(inflate + 1):
            near_front = _dilate(near_front)
        goal = near_front & safe
        rr, cc = start
        k = max(1, int(self.p.arrive_m / self.p.cell_m))
        goal[max(0, rr - k): rr + k + 1, max(0, cc - k): cc + k + 1] = False
        return goal if goal.any() else None

    def _move_safe(self, safe: np.ndarray, x: float, y: float, yaw: float) -> bool:
        """Whether a move from (x, y) along yaw ends, and passes its midpoint, on safe cells."""
        m = self.map
        assert m is not None
        for f in (0.5, 1.0):
            r, c = m.cell(x + f * self.step_size_m * math.cos(yaw), y + f * self.step_size_m * math.sin(yaw))
            if not (0 <= r < m.n and 0 <= c < m.n and safe[r, c]):
                return False
        return True

    def _search(self, safe: np.ndarray, x: float, y: float, yaw: float, goal: np.ndarray | None, horizon: int) -> Any:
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
            if valid and (nxt != int(Action.MOVE_FORWARD) or self._move_safe(safe, x, y, yaw)):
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
        lat = self._search(safe, x, y, yaw, goal, horizon) if goal is not None else None
        if (lat is None or lat.goal_index < 0) and m.ignored.any():
            m.ignored[:] = False  # everything left was given up on once: try those again
            goal = self._goal_cells(start, safe)
            lat = self._search(safe, x, y, yaw, goal, horizon) if goal is not None else None
        if lat is not None and lat.goal_index >= 0:
            i = lat.goal_index
            self.target, self.wandering = (int(lat.rc[i, 0]), int(lat.rc[i, 1])), False
        else:  # no frontier left: walk somewhere far rather than turning on the spot
            lat = self._search(safe, x, y, yaw, None, 2 * self.p.wander_steps)
            far = np.nonzero(lat.steps >= max(1, self.p.wander_steps // 2))[0]
            far = far[np.hypot(lat.x[far] - x, lat.y[far] - y) > 1e-6]
            if not len(far):  # its map shows no free move: try every heading
                return self._probe(x, y, yaw, start=True) or Action.ROTATE_LEFT
            d = np.hypot(lat.x[far] - x, lat.y[far] - y)
            best = far[d >= d.max() - self.p.cell_m]
            i = int(best[int(self.rng.integers(len(best)))])
            self.target, self.wandering = (int(lat.rc[i, 0]), int(lat.rc[i, 1])), True
        self.plan = lat.actions_to(i)
        self.pursuit = 0
        if not self.plan:
            return Action.ROTATE_LEFT
        return Action(self.plan.pop(0))

    # -- the legacy explorer ------------------------------------------------------------------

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
        nxt = _dilate(wave) & safe & ~reached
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
