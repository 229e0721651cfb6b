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
   own action lattice (cell × heading, :func:`semx.baselines.lattice.lattice_search`) over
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
from pydantic import BaseModel, Field

from semx.baselines.frontier_legacy import LegacyExplorer
from semx.baselines.frontier_repaired import RepairedExplorer
from semx.baselines.ownmap import SeenMap
from semx.baselines.params import OwnMapParams
from semx.baselines.probing import Prober
from semx.baselines.views import ViewModel
from semx.errors import SemxError
from semx.perception.mapping import FREE, OCCUPIED, UNKNOWN, OccupancyMap, dilate as _dilate  # noqa: F401 (re-exported)
from semx.protocols import Action, CameraIntrinsics, Frame, PluginContext


class FrontierParams(OwnMapParams):
    """Tuning of the frontier explorer (``docs/evaluation.md``, baselines); its map's fields are
    :class:`~semx.baselines.params.OwnMapParams`'."""

    lookahead_m: float = Field(0.5, gt=0.0, le=10.0, description="It steers towards the path point this far ahead, metres.")
    min_frontier_cells: int = Field(3, ge=1, le=10_000, description="Frontier regions smaller than this are ignored, cells.")
    arrive_m: float = Field(0.3, gt=0.0, le=10.0, description="A target this near counts as reached, metres.")
    ignore_m: float = Field(0.4, ge=0.0, le=10.0, description="Frontier this near a target looked at (or given up) is not chosen again, metres.")
    give_up_steps: int = Field(40, ge=1, le=100_000, description="A target pursued this many steps is given up.")
    legacy: bool = Field(False, description="The explorer as it was before its repairs, action for action (full start turn, seen floor to max_range_m, nearest frontier by path length, no stuck escape); the options below are then ignored.")
    turn_cost: float = Field(1.0, ge=0.0, le=10.0, description="Cost of one turn in moves when it picks a target (1: every action counts alike).")
    start_turn: Literal["auto", "full", "none"] = Field("auto", description="At the start: auto turns while a turn still shows unknown floor, full turns once round, none does not turn.")
    start_gain_m2: float = Field(0.25, ge=0.0, le=100.0, description="auto start turn: stop once the headings left would show less new floor than this, m² (unknown cells counted as floor).")


class FrontierPolicy(RepairedExplorer, LegacyExplorer):
    """Yamauchi-style frontier exploration on the agent's own occupancy grid: the per-frame map
    update here, the decisions in :class:`~semx.baselines.frontier_repaired.RepairedExplorer`
    and (``legacy``) :class:`~semx.baselines.frontier_legacy.LegacyExplorer`."""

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
