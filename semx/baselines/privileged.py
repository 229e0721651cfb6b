"""``privileged-tour``: a reference that reads the scene's ground truth (``privileged = True``).

It is not an explorer a robot could run: it plans on the scene's true top-down map
(``env.scene.top_down()``: reachable floor, occupancy) and knows exactly which reachable floor
cells the coverage metric has counted so far. It shows how much floor a good tour can bring
into view in the episode's steps. It is a greedy heuristic, **not** a bound: a better tour may
exist, and nothing here proves how much better.

1. *Map*: reachable floor and occupancy at 0.1 m (what coverage counts); obstacles that block
   the view are the occupancy shrunk by the agent's radius (the occupancy grid marks where the
   body's centre cannot stand, which is wider than the obstacle). Moves are checked on the
   reachable grid at 0.05 m; a blocked move takes the cell it aimed at out of that grid.
2. *Seen*: the floor cells the metric has counted, computed as the metric does
   (:class:`semx.evaluation.metrics.CoverageGrid`) from the frames it saw. A cell that was in
   the predicted view of a frame but was not counted is not aimed at again.
3. *Tour*: every ``replan_every`` actions it searches its action lattice
   (:func:`semx.baselines.lattice.lattice_search`: moves and turns, each one action) over the
   steps left in the episode, ray-casts for candidate poses (cells on a grid of ``stride``
   cells × 12 headings) the reachable floor not yet counted that each would bring into view,
   and heads for the pose with the most new floor per action, ``gain / (actions + step_bias)``;
   a viewpoint is a (pose, heading) and the tour the sequence of them it visits, cut to the
   episode's ``max_steps``. When no pose shows anything new by its occlusion model, it scores
   views without occlusion (the floor left is behind something); with nothing left at all it
   walks to a far reachable cell.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, Field

from semx.baselines.lattice import lattice_search, state_gains, subsample, unique_cells
from semx.baselines.ownmap import clearance
from semx.baselines.params import ViewpointParams
from semx.baselines.views import ViewModel, view_gain, view_mask
from semx.errors import SemxError
from semx.protocols import Action, CameraIntrinsics, Frame, PluginContext, TopDownMap


class PrivilegedTourParams(ViewpointParams):
    """Tuning of the privileged tour (``docs/evaluation.md``, baselines); its map cell and its
    viewpoint choice's fields are :class:`~semx.baselines.params.ViewpointParams`'."""

    move_cell_m: float = Field(0.05, gt=0.0, le=1.0, description="Cell of the ground-truth map it checks moves on, metres.")
    agent_radius_m: float = Field(0.2, ge=0.0, le=2.0, description="The agent's radius: occupancy shrunk by this is what blocks the view, metres.")
    horizon: int = Field(60, ge=1, le=10_000, description="Viewpoints at most this many actions away (and never beyond the episode's end).")


def _top_down(scene: Any, cell: float) -> TopDownMap:
    try:
        top: TopDownMap = scene.top_down(cell_size=cell)
    except TypeError:
        top = scene.top_down()
    return top


class PrivilegedTourPolicy:
    """Greedy viewpoint tour on the scene's ground-truth map (privileged)."""

    Params: ClassVar[type[BaseModel]] = PrivilegedTourParams
    privileged: ClassVar[bool] = True

    def __init__(self, params: PrivilegedTourParams | None = None, ctx: PluginContext | None = None):
        extras = dict(ctx.extras) if ctx is not None else {}
        self.name = "privileged-tour"
        self.p = params or PrivilegedTourParams()
        self.camera: CameraIntrinsics | None = ctx.camera if ctx is not None else None
        self.extras = extras
        self.visibility_m = float(extras.get("visibility_m", 3.0))
        self.max_steps = int(extras.get("max_steps", 100))
        self.view: ViewModel | None = None
        self._scene_key: Any = None
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.t = 0
        self.plan: list[int] = []
        self.played = 0
        self.grid: Any = None
        self.last_action: Action | None = None
        self.last_pose: tuple[float, float, float] | None = None

    def _load(self, env: Any, frame: Frame) -> None:
        from semx.evaluation.metrics import CoverageGrid

        scene = env.scene
        key = (id(scene), frame.scene_id)
        if key != self._scene_key:
            top = _top_down(scene, self.p.cell_m)
            fine = _top_down(scene, self.p.move_cell_m)
            self.top, self.fine = top, fine
            occ = np.asarray(top.occupancy, bool)
            # the occupancy marks where the body's centre cannot be: the obstacle is that, shrunk
            self.occluder = occ & (clearance(~occ, top.cell_size) >= self.p.agent_radius_m - 1e-6)
            self.reach = np.asarray(fine.reachable, bool)
            self._scene_key = key
        self.grid = CoverageGrid(self.top, self.visibility_m)
        self.safe = self.reach.copy()
        self.viewed = np.zeros_like(self.grid.seen)  # in a frame's predicted view, yet not counted
        self.viewed_open = np.zeros_like(self.grid.seen)  # the same, without occlusion
        self.open = np.zeros_like(self.occluder)

    def __call__(self, obs: Any, env: Any) -> Action:
        frame: Frame = env.last_frame
        camera = frame.camera or self.camera
        if camera is None:
            raise SemxError("privileged-tour: the frame carries no camera intrinsics")
        if self.view is None or self.camera is not camera:
            self.camera = camera
            self.view = ViewModel.from_context(camera, self.extras, radius_m=self.visibility_m)
        if self.grid is None:
            self._load(env, frame)
        self.grid.observe(frame, camera)
        pose = frame.pose
        top = self.top
        for occ, viewed in ((self.occluder, self.viewed), (self.open, self.viewed_open)):
            r, c = view_mask(occ, top.origin, top.cell_size, (pose.x, pose.y, pose.yaw), self.view.shrunk())
            viewed[r, c] = True
        moved = self.last_pose is not None and (
            abs(self.last_pose[0] - pose.x) + abs(self.last_pose[1] - pose.y) > 1e-6)
        blocked = self.last_action == Action.MOVE_FORWARD and (frame.collided or not moved)
        if blocked:
            step = float(self.extras.get("step_size_m", 0.25))
            fine = self.fine
            for f in (0.5, 1.0):
                row = int(math.floor((pose.y + f * step * math.sin(pose.yaw) - fine.origin[1]) / fine.cell_size))
                col = int(math.floor((pose.x + f * step * math.cos(pose.yaw) - fine.origin[0]) / fine.cell_size))
                if 0 <= row < self.safe.shape[0] and 0 <= col < self.safe.shape[1]:
                    self.safe[row, col] = False
        action = self._decide(pose.x, pose.y, pose.yaw, blocked)
        self.t += 1
        self.last_action, self.last_pose = action, (pose.x, pose.y, pose.yaw)
        return action

    def _decide(self, x: float, y: float, yaw: float, blocked: bool) -> Action:
        if blocked:
            self.plan = []
        if self.plan and self.played < self.p.replan_every:
            self.played += 1
            return Action(self.plan.pop(0))
        left = max(1, self.max_steps - self.t)
        plan = self._choose(x, y, yaw, min(self.p.horizon, left))
        if plan is None:
            plan = self._choose(x, y, yaw, left, occlusion=False)
        if plan is None:
            plan = self._wander(x, y, yaw)
        self.plan, self.played = plan or [], 1
        if not self.plan:
            return Action.ROTATE_LEFT
        return Action(self.plan.pop(0))

    def _wander(self, x: float, y: float, yaw: float) -> list[int] | None:
        assert self.view is not None
        fine = self.fine
        lat = lattice_search(self.safe, fine.origin, fine.cell_size, (x, y, yaw), self.view, max_steps=24)
        if not len(lat):
            return None
        i = int(np.argmax(np.hypot(lat.x - x, lat.y - y)))
        return lat.actions_to(i) or None

    def _choose(self, x: float, y: float, yaw: float, horizon: int, occlusion: bool = True) -> list[int] | None:
        assert self.view is not None
        fine, top = self.fine, self.top
        lat = lattice_search(self.safe, fine.origin, fine.cell_size, (x, y, yaw), self.view, max_steps=horizon)
        # score on the coarse map: each state's coarse cell
        rows = np.floor((lat.y - top.origin[1]) / top.cell_size).astype(np.int64)
        cols = np.floor((lat.x - top.origin[0]) / top.cell_size).astype(np.int64)
        rc = np.stack([rows, cols], axis=1)
        cells, inv = unique_cells(rc)
        keep = subsample(cells, self.p.stride)
        if not len(keep):
            return None
        pos = np.stack([top.origin[0] + (cells[keep, 1] + 0.5) * top.cell_size,
                        top.origin[1] + (cells[keep, 0] + 0.5) * top.cell_size], axis=1)
        viewed = self.viewed if occlusion else self.viewed_open
        weight = (self.grid.reachable & ~self.grid.seen & ~viewed).astype(np.float64)
        occluder = self.occluder if occlusion else self.open
        gain = view_gain(weight, occluder, top.origin, top.cell_size, pos, self.view, yaw)
        picked = state_gains(gain, len(cells), keep, inv, lat, self.view.headings)
        if picked is None:
            return None
        idx, g = picked
        if float(g.max()) <= 0.0:
            return None
        score = g / (lat.steps[idx] + self.p.step_bias)
        i = int(idx[int(np.argmax(score))])
        return lat.actions_to(i)
