"""``nbv`` and ``nbv-objects``: a turn-aware next-best-view planner on the agent's own map.

It reads the env's ``last_frame`` (depth, pose, camera) and never the scene's ground truth.

1. Its map is the frontier explorer's (:class:`semx.baselines.ownmap.SeenMap`): passable and
   occupied cells from depth out to ``max_range_m``, seen floor within the coverage radius
   (``visibility_m`` of the context). Cells that were inside the predicted view of a frame
   (field of view, blind zone, radius, occlusion by its own occupied cells) but did not show
   floor are *viewed*: looking at them again would show nothing either.
2. Every ``replan_every`` actions (and after a blocked move) it searches its action lattice
   (:func:`~semx.baselines.lattice.lattice_search`): the fewest actions, moves and turns
   alike, to every (cell, heading) up to ``horizon`` actions away over passable cells clear of
   occupied ones by ``robot_radius_m``.
3. For candidate cells (on a grid of ``stride`` cells) and each of the 12 headings it ray-casts
   over its own map the floor that pose would bring into view (:func:`~semx.baselines.views.view_gain`):
   passable floor not yet seen counts 1, unknown cells ``unknown_weight`` (potential new
   floor), seen or viewed cells 0; occupied cells stop a ray.
4. It picks the pose with the highest ``gain / (actions + step_bias)`` and plays the first
   actions towards it. When nothing within the horizon is worth ``min_gain_m2`` it searches the
   whole remaining episode; with nothing left at all it walks to a far reachable cell. After
   ``stuck_steps`` steps without moving or new seen floor it drops its plan, and the cells
   around the pose it aimed for stop counting. Where its map shows no free move (a start
   wedged between obstacles), or after ``probe_steps`` steps without moving, it tries a move
   in every heading in turn, the most open by its map first; a blocked move is never planned
   again.

``nbv-objects`` (:class:`NbvObjectsPolicy`) also values what its *detector* has not yet
covered. It builds the spec's detector (``env.run_spec.detector``, the detector the evaluator
measures with, seeded on its own) and runs it on the frame it sees, as a deployed agent would
run its detector on its camera image. It reads only what a detector reports: labels,
confidences and boxes; it never reads instance ids, ``Frame.objects``, ``Frame.seg`` or the
scene's object list. A detection is placed on its own map by the box's centre column and the
median depth inside the box; detections of one label closer than ``2 · site_radius_m`` are
taken for one object, which keeps its best confidence. Occupied and unknown cells that were
within ``object_range_m`` in view of a detector-run frame are *scanned*; the rest (where the
detector has had no chance to fire) are worth ``objects`` per m² when they come into such a
view, and an object whose best confidence is still below ``confidence_target`` is worth
``confidence_value`` m² per unit of the shortfall to a pose that has it in view from nearer
than ``closer`` times the nearest distance it was looked at from, detected or not (a nearer
look is what raises a detector's confidence; that distance only shrinks, so it cannot stare).
Without a detector in the env (a bare scene) it plans as ``nbv``.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, cast

import numpy as np
from pydantic import BaseModel, Field

from semx.baselines.lattice import far_state, lattice_search, state_gains, subsample, unique_cells
from semx.baselines.object_sites import ObjectSites
from semx.baselines.ownmap import SeenMap, move_is_safe, safe_cells
from semx.baselines.params import OwnMapParams, ViewpointParams
from semx.baselines.probing import Prober, move_clearance
from semx.baselines.views import ViewModel, view_gain, view_mask
from semx.errors import SemxError
from semx.perception.mapping import FREE, OCCUPIED, UNKNOWN
from semx.protocols import Action, CameraIntrinsics, Frame, PluginContext


class NbvParams(OwnMapParams, ViewpointParams):
    """Tuning of the next-best-view planner (``docs/evaluation.md``, baselines); its map's and
    its viewpoint choice's fields are :class:`~semx.baselines.params.OwnMapParams`' and
    :class:`~semx.baselines.params.ViewpointParams`'."""

    horizon: int = Field(30, ge=1, le=1000, description="Candidate poses at most this many actions away.")
    unknown_weight: float = Field(0.7, ge=0.0, le=1.0, description="Value of an unknown cell in view relative to unseen passable floor.")
    min_gain_m2: float = Field(0.05, ge=0.0, le=100.0, description="A pose showing less new floor than this is not worth the trip, m².")
    objects: float = Field(0.0, ge=0.0, le=100.0, description="Value per m² of space its detector has not yet scanned (0: plain nbv; nbv-objects defaults to 1).")
    object_range_m: float = Field(2.5, gt=0.0, le=20.0, description="A cell within this distance in view of a detector-run frame counts as scanned, metres.")
    object_height_m: float = Field(0.7, ge=0.0, le=3.0, description="Height at which objects are looked for (sets the blind zone of the object view), metres.")
    confidence_target: float = Field(0.9, ge=0.0, le=1.0, description="A detected object whose best confidence is below this is still worth a closer look.")
    confidence_value: float = Field(2.0, ge=0.0, le=1000.0, description="What a nearer look at a detected object is worth per unit of its confidence shortfall, in m² of new floor (only with objects > 0).")
    closer: float = Field(0.6, gt=0.0, le=1.0, description="A look at a detected object counts when it is nearer than this times the nearest distance it was looked at from.")
    site_radius_m: float = Field(0.3, gt=0.0, le=5.0, description="A detection is placed on its map as a disc of this radius; two of one label closer than twice this are one object, metres.")


class NbvPolicy(ObjectSites):
    """Next-best-view exploration on the agent's own occupancy grid (the detector's sites, for
    ``nbv-objects``, in :class:`~semx.baselines.object_sites.ObjectSites`)."""

    Params: ClassVar[type[BaseModel]] = NbvParams
    privileged: ClassVar[bool] = False
    default_name: ClassVar[str] = "nbv"

    def __init__(self, params: NbvParams | None = None, ctx: PluginContext | None = None):
        extras = dict(ctx.extras) if ctx is not None else {}
        self.name = self.default_name
        self.p: NbvParams = cast(NbvParams, params or self.Params())
        self.ctx = ctx or PluginContext()
        self.camera: CameraIntrinsics | None = ctx.camera if ctx is not None else None
        self.extras = extras
        self.step_size_m = float(extras.get("step_size_m", 0.25))
        self.max_steps = int(extras.get("max_steps", 100))
        self.seen_range = float(self.p.seen_range_m or extras.get("visibility_m", 3.0))
        self.view: ViewModel | None = None
        self.obj_view: ViewModel | None = None
        self.detector: Any = None
        self._detector_for: Any = None
        self.reset(0)

    # -- episode ------------------------------------------------------------------------------

    def reset(self, seed: int) -> None:
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        self.map: SeenMap | None = None
        self.viewed: np.ndarray | None = None
        self.scanned: np.ndarray | None = None
        self.sites: list[list[Any]] = []  # [label, x, y, best confidence, nearest distance] per object it detected
        self.t = 0
        self.plan: list[int] = []
        self.played = 0  # actions of the plan played since it was made
        self.target: tuple[int, int] | None = None
        self.wandering = False
        self.last_action: Action | None = None
        self.last_pose: tuple[float, float, float] | None = None
        self.still = 0
        self.unmoved = 0
        self.visited: set[tuple[int, int]] = set()  # cells it has stood on
        self.prober: Prober | None = None
        self.last_seen = 0
        self.tabu: np.ndarray | None = None
        self.plan_s = 0.0
        if self.detector is not None:
            self.detector.reset(self._detector_seed())

    # -- acting -------------------------------------------------------------------------------

    def __call__(self, obs: Any, env: Any) -> Action:
        frame: Frame = env.last_frame
        camera = frame.camera or self.camera
        if camera is None:
            raise SemxError(f"{self.name}: the frame carries no camera intrinsics")
        if self.view is None or self.camera is not camera:
            self.camera = camera
            self.view = ViewModel.from_context(camera, self.extras, radius_m=self.seen_range)
            cam = camera
            blind = max(0.0, cam.height_m - self.p.object_height_m) * cam.fy / max(cam.cy, 1e-6)
            self.obj_view = ViewModel(self.view.half_fov, blind, self.p.object_range_m,
                                      self.view.rotation, self.view.step_m)
        pose = frame.pose
        if self.map is None:
            self.map = SeenMap((pose.x, pose.y), self.p, self.seen_range)
            shape = self.map.state.shape
            self.viewed = np.zeros(shape, bool)
            self.tabu = np.zeros(shape, bool)
            self.scanned = np.zeros(shape, bool)
        m = self.map
        moved = self.last_pose is not None and (
            abs(self.last_pose[0] - pose.x) + abs(self.last_pose[1] - pose.y) > 1e-6)
        blocked = self.last_action == Action.MOVE_FORWARD and (frame.collided or not moved)
        if blocked:
            ahead = self.p.robot_radius_m + 0.5 * self.step_size_m
            m.mark_blocked(pose.x + ahead * math.cos(pose.yaw), pose.y + ahead * math.sin(pose.yaw))
            m.mark_move_blocked(pose.x, pose.y, pose.yaw, self.view.rotation)
        m.integrate(frame, camera)
        occ = m.state == OCCUPIED
        assert self.view is not None and self.viewed is not None
        r, c = view_mask(occ, m.origin, m.p.cell_m, (pose.x, pose.y, pose.yaw), self.view.shrunk())
        self.viewed[r, c] = True
        det = self._ensure_detector(env)
        if det is not None and self.obj_view is not None and self.scanned is not None:
            r, c = view_mask(occ, m.origin, m.p.cell_m, (pose.x, pose.y, pose.yaw), self.obj_view,
                             count_occluder=True)
            self.scanned[r, c] = True
            self._looked(pose.x, pose.y, pose.yaw)
            self._place_detections(frame, camera, list(det.detect(frame)))
        self.still = 0 if (moved or m.seen_count > self.last_seen) else self.still + 1
        self.unmoved = 0 if moved else self.unmoved + 1
        self.visited.add(m.cell(pose.x, pose.y))
        self.last_seen = m.seen_count
        action = self._decide(pose.x, pose.y, pose.yaw, blocked)
        self.t += 1
        self.last_action, self.last_pose = action, (pose.x, pose.y, pose.yaw)
        return action

    def _safe(self, x: float, y: float) -> np.ndarray:
        m = self.map
        assert m is not None
        return safe_cells(m, self.p.robot_radius_m + 0.5 * self.p.cell_m, near=(x, y), near_m=0.35,
                          near_clearance_m=self.p.cell_m)

    def _decide(self, x: float, y: float, yaw: float, blocked: bool) -> Action:
        m = self.map
        assert m is not None and self.tabu is not None
        if blocked:
            self.plan = []
        probe = self._probe(x, y, yaw)
        if probe is not None:
            return probe
        if self.still >= self.p.stuck_steps:
            if self.target is not None:  # what it aimed at did not come into view: drop it
                r, c = self.target
                k = max(1, int(round(0.4 / m.p.cell_m)))
                self.tabu[max(0, r - k): r + k + 1, max(0, c - k): c + k + 1] = True
            self.plan, self.target, self.still = [], None, 0
        safe = self._safe(x, y)
        if self.plan and self.played < self.p.replan_every:
            nxt = self.plan[0]
            if nxt != int(Action.MOVE_FORWARD) or move_is_safe(m, safe, x, y, yaw, self.step_size_m):
                self.played += 1
                return Action(self.plan.pop(0))
        self.plan, self.played = [], 0
        left = max(1, self.max_steps - self.t)
        plan = self._choose(safe, x, y, yaw, min(self.p.horizon, left))
        if plan is None and left > self.p.horizon:
            plan = self._choose(safe, x, y, yaw, left)
        if plan is None:
            plan = self._wander(safe, x, y, yaw)
        if not plan:  # its map shows no free move: try every heading
            return self._probe(x, y, yaw, start=True) or Action.ROTATE_LEFT
        self.plan = plan
        self.played = 1
        return Action(self.plan.pop(0))

    def _probe(self, x: float, y: float, yaw: float, start: bool = False) -> Action | None:
        """The next try of a sweep over the headings (started here when ``start``, or after
        ``probe_steps`` steps without moving); None when there is none to make."""
        assert self.view is not None
        if self.prober is None:
            self.prober = Prober(self.view)
        if not self.prober.active and (start or (self.unmoved >= self.p.probe_steps and self.still >= 3)):
            assert self.map is not None
            self.prober.start(x, y, yaw, move_clearance(self.map, x, y, yaw, self.view, self.visited))
            self.plan, self.target = [], None
        if not self.prober.active:
            return None
        a = self.prober.next(x, y, yaw)
        if a is None:
            self.unmoved = 0
            return None
        return Action(a)

    def gain_weights(self) -> np.ndarray:
        """What each cell of its map is worth when it comes into view (see the module doc)."""
        m = self.map
        assert m is not None and self.viewed is not None and self.tabu is not None
        w = np.where(m.state == FREE, 1.0, np.where(m.state == UNKNOWN, self.p.unknown_weight, 0.0))
        w[m.seen | self.viewed | self.tabu] = 0.0
        return w

    def _choose(self, safe: np.ndarray, x: float, y: float, yaw: float, horizon: int) -> list[int] | None:
        m = self.map
        assert m is not None and self.view is not None
        lat = lattice_search(safe, m.origin, m.p.cell_m, (x, y, yaw), self.view, max_steps=horizon,
                             blocked=m.blocked_mask(yaw, self.view.rotation))
        cells, inv = unique_cells(lat.rc)
        keep = subsample(cells, self.p.stride)
        here = m.cell(x, y)
        is_here = np.nonzero((cells[:, 0] == here[0]) & (cells[:, 1] == here[1]))[0]
        keep = np.union1d(keep, is_here)
        if not len(keep):
            return None
        pos = np.stack([m.origin[0] + (cells[keep, 1] + 0.5) * m.p.cell_m,
                        m.origin[1] + (cells[keep, 0] + 0.5) * m.p.cell_m], axis=1)
        if len(is_here):  # the agent's own cell: its exact position
            pos[np.searchsorted(keep, is_here[0])] = (x, y)
        occ = m.state == OCCUPIED
        gain = view_gain(self.gain_weights(), occ, m.origin, m.p.cell_m, pos, self.view, yaw)
        if self.p.objects > 0 and self.detector is not None and self.obj_view is not None:
            gain = gain + view_gain(self._object_weight(), occ, m.origin, m.p.cell_m, pos,
                                    self.obj_view, yaw, count_occluder=True) + self._site_gain(pos, yaw)
        picked = state_gains(gain, len(cells), keep, inv, lat, self.view.headings)
        if picked is None:
            return None
        idx, g = picked
        if float(g.max()) < self.p.min_gain_m2:
            return None
        score = g / (lat.steps[idx] + self.p.step_bias)
        i = int(idx[int(np.argmax(score))])
        self.target = (int(lat.rc[i, 0]), int(lat.rc[i, 1]))
        return lat.actions_to(i)

    def _wander(self, safe: np.ndarray, x: float, y: float, yaw: float) -> list[int] | None:
        m = self.map
        assert m is not None and self.view is not None
        lat = lattice_search(safe, m.origin, m.p.cell_m, (x, y, yaw), self.view, max_steps=2 * self.p.wander_steps,
                             blocked=m.blocked_mask(yaw, self.view.rotation))
        i = far_state(lat, x, y, self.p.wander_steps, m.p.cell_m, self.rng)
        if i is None:
            return None
        self.target = None
        return lat.actions_to(i)


class NbvObjectsParams(NbvParams):
    """``nbv`` with the object-seeking term on (``objects: 1``)."""

    objects: float = Field(1.0, ge=0.0, le=100.0, description="Value per m² of space its detector has not yet scanned (0: plain nbv).")


class NbvObjectsPolicy(NbvPolicy):
    """``nbv`` that also values space its detector has not yet scanned (see the module doc)."""

    Params: ClassVar[type[BaseModel]] = NbvObjectsParams
    default_name: ClassVar[str] = "nbv-objects"
