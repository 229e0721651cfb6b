"""``nbv`` and ``nbv-objects``: a turn-aware next-best-view planner on the agent's own map.

It reads the env's ``last_frame`` (depth, pose, camera) and never the scene's ground truth.

1. Its map is the frontier explorer's (:class:`semx.baselines.planning.SeenMap`): passable and
   occupied cells from depth out to ``max_range_m``, seen floor within the coverage radius
   (``visibility_m`` of the context). Cells that were inside the predicted view of a frame
   (field of view, blind zone, radius, occlusion by its own occupied cells) but did not show
   floor are *viewed*: looking at them again would show nothing either.
2. Every ``replan_every`` actions (and after a blocked move) it searches its action lattice
   (:func:`~semx.baselines.planning.lattice_search`): the fewest actions, moves and turns
   alike, to every (cell, heading) up to ``horizon`` actions away over passable cells clear of
   occupied ones by ``robot_radius_m``.
3. For candidate cells (on a grid of ``stride`` cells) and each of the 12 headings it ray-casts
   over its own map the floor that pose would bring into view (:func:`~semx.baselines.planning.view_gain`):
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
from pydantic import BaseModel, ConfigDict, Field

from semx.baselines.planning import (
    Prober,
    move_clearance,
    SeenMap,
    ViewModel,
    lattice_search,
    safe_cells,
    subsample,
    unique_cells,
    view_gain,
    view_mask,
)
from semx.errors import SemxError
from semx.perception.mapping import FREE, OCCUPIED, UNKNOWN
from semx.protocols import Action, CameraIntrinsics, Frame, PluginContext


class NbvParams(BaseModel):
    """Tuning of the next-best-view planner (``docs/evaluation.md``, baselines)."""

    model_config = ConfigDict(extra="forbid")

    cell_m: float = Field(0.1, gt=0.0, le=1.0, description="Cell size of its own map, metres.")
    extent_m: float = Field(32.0, gt=0.0, le=500.0, description="Side of its square map, centred on the start pose, metres.")
    max_range_m: float = Field(4.0, gt=0.0, le=100.0, description="Depth used for passable and occupied cells, metres (seen floor stops at the coverage radius).")
    seen_range_m: float | None = Field(None, gt=0.0, le=100.0, description="Radius of its seen-floor map and of a view's gain, metres; null: the coverage metric's visibility_m.")
    robot_radius_m: float = Field(0.2, ge=0.0, le=2.0, description="It plans through cells whose centre is farther than this (plus half a cell) from any occupied cell, metres.")
    horizon: int = Field(30, ge=1, le=1000, description="Candidate poses at most this many actions away.")
    replan_every: int = Field(2, ge=1, le=1000, description="Actions played towards the chosen pose before it plans again.")
    stride: int = Field(2, ge=1, le=20, description="Candidate cells lie on a grid of this many map cells.")
    unknown_weight: float = Field(0.7, ge=0.0, le=1.0, description="Value of an unknown cell in view relative to unseen passable floor.")
    step_bias: float = Field(2.0, ge=0.0, le=1000.0, description="Score of a pose: gain / (actions + step_bias).")
    min_gain_m2: float = Field(0.05, ge=0.0, le=100.0, description="A pose showing less new floor than this is not worth the trip, m².")
    stuck_steps: int = Field(6, ge=1, le=10_000, description="Steps without moving and without new seen floor after which it drops its plan and the cells it aimed at.")
    wander_steps: int = Field(12, ge=1, le=1000, description="With nothing left to see it walks to a reachable cell about this many actions away.")
    probe_steps: int = Field(12, ge=1, le=10_000, description="After this many steps without moving (the last 3 without new seen floor), or when its map shows no free move, it tries a move in every heading in turn.")
    objects: float = Field(0.0, ge=0.0, le=100.0, description="Value per m² of space its detector has not yet scanned (0: plain nbv; nbv-objects defaults to 1).")
    object_range_m: float = Field(2.5, gt=0.0, le=20.0, description="A cell within this distance in view of a detector-run frame counts as scanned, metres.")
    object_height_m: float = Field(0.7, ge=0.0, le=3.0, description="Height at which objects are looked for (sets the blind zone of the object view), metres.")
    confidence_target: float = Field(0.9, ge=0.0, le=1.0, description="A detected object whose best confidence is below this is still worth a closer look.")
    confidence_value: float = Field(2.0, ge=0.0, le=1000.0, description="What a nearer look at a detected object is worth per unit of its confidence shortfall, in m² of new floor (only with objects > 0).")
    closer: float = Field(0.6, gt=0.0, le=1.0, description="A look at a detected object counts when it is nearer than this times the nearest distance it was looked at from.")
    site_radius_m: float = Field(0.3, gt=0.0, le=5.0, description="A detection is placed on its map as a disc of this radius; two of one label closer than twice this are one object, metres.")


class NbvPolicy:
    """Next-best-view exploration on the agent's own occupancy grid."""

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

    def _detector_seed(self) -> int:
        from semx.seeding import derive

        return int(derive(self.seed, "nbv-objects-detector"))

    # -- the detector (nbv-objects) -------------------------------------------------------------

    def _ensure_detector(self, env: Any) -> Any:
        """The spec's detector, built once per env from its registry (None without one)."""
        if self.p.objects <= 0:
            return None
        if self._detector_for is env:
            return self.detector
        self._detector_for = env
        self.detector = None
        spec = getattr(env, "run_spec", None)
        registry = getattr(env, "registry", None)
        scene = getattr(env, "scene", None)
        if spec is None or registry is None or getattr(spec, "detector", None) is None:
            return None
        ctx = PluginContext(seed=self._detector_seed(), camera=self.camera)
        det = registry.create("detector", spec.detector.plugin, spec.detector.params, ctx, path="detector.params")
        if scene is not None and hasattr(scene, "object_classes"):
            det.set_vocabulary(scene.object_classes())  # the class catalogue, not the room's objects
        det.reset(self._detector_seed())
        self.detector = det
        return det

    def _place_detections(self, frame: Frame, camera: CameraIntrinsics, dets: list[Any]) -> None:
        """Each detection's box centre column and median depth in the box → a point on its map;
        detections of one label within ``2 · site_radius_m`` are one object (a *site*) keeping
        its best confidence and the nearest distance it was seen from. Instance ids are never
        read."""
        m = self.map
        assert m is not None
        depth = np.asarray(frame.depth, dtype=np.float64)
        h, w = depth.shape
        k = camera.resized(w, h)
        pose = frame.pose
        for d in dets:
            x0, y0, x1, y1 = (int(v) for v in d.bbox)
            x0, x1 = max(0, min(w - 1, x0)), max(1, min(w, x1))
            y0, y1 = max(0, min(h - 1, y0)), max(1, min(h, y1))
            patch = depth[y0:y1, x0:x1]
            patch = patch[np.isfinite(patch) & (patch < camera.far * 0.999)]
            if not patch.size:
                continue
            z = float(np.median(patch))
            u = 0.5 * (x0 + x1 - 1)
            left = (k.cx - u) * z / k.fx
            wx = pose.x + math.cos(pose.yaw) * z - math.sin(pose.yaw) * left
            wy = pose.y + math.sin(pose.yaw) * z + math.cos(pose.yaw) * left
            conf, dist = float(d.confidence), math.hypot(z, left)
            for site in self.sites:
                if site[0] == d.label and math.hypot(site[1] - wx, site[2] - wy) <= 2 * self.p.site_radius_m:
                    site[3], site[4] = max(site[3], conf), min(site[4], dist)
                    break
            else:
                self.sites.append([d.label, wx, wy, conf, dist])

    def _looked(self, x: float, y: float, yaw: float) -> None:
        """Every site in this frame's object view was looked at from here, detected or not:
        its nearest distance shrinks, so a pose that failed to show it better is not aimed at
        again."""
        assert self.obj_view is not None
        for site in self.sites:
            dx, dy = site[1] - x, site[2] - y
            dist = math.hypot(dx, dy)
            rel = (math.atan2(dy, dx) - yaw + math.pi) % (2 * math.pi) - math.pi
            if (abs(rel) <= self.obj_view.half_fov - 0.1 and dist <= self.obj_view.radius_m
                    and dist * math.cos(rel) >= self.obj_view.blind_m):
                site[4] = min(site[4], dist)

    def _object_weight(self) -> np.ndarray:
        """``objects`` per m² on occupied and unknown cells not yet scanned."""
        m = self.map
        assert m is not None and self.scanned is not None
        surface = (m.state == OCCUPIED) | (m.state == UNKNOWN)
        out: np.ndarray = np.where(surface & ~self.scanned, self.p.objects, 0.0)
        return out

    def _site_gain(self, pos: np.ndarray, yaw0: float) -> np.ndarray:
        """``(P, K)``: for each candidate pose, ``confidence_value`` times the confidence
        shortfall of every site it would see from nearer than ``closer`` times the nearest
        distance that site was looked at from (a nearer look is what raises confidence)."""
        assert self.obj_view is not None and self.view is not None
        K = self.view.headings
        out = np.zeros((len(pos), K))
        live = [s for s in self.sites if s[3] < self.p.confidence_target]
        if not live or self.p.confidence_value <= 0:
            return out
        sx = np.array([s[1] for s in live])
        sy = np.array([s[2] for s in live])
        value = self.p.confidence_value * (self.p.confidence_target - np.array([s[3] for s in live]))
        nearest = np.array([s[4] for s in live])
        dx, dy = sx[None, :] - pos[:, 0:1], sy[None, :] - pos[:, 1:2]
        dist = np.hypot(dx, dy)
        ok = (dist <= self.p.closer * nearest[None, :]) & (dist <= self.obj_view.radius_m)
        bearing = np.arctan2(dy, dx)
        for k in range(K):
            rel = (bearing - (yaw0 + k * self.view.rotation) + math.pi) % (2 * math.pi) - math.pi
            inside = ok & (np.abs(rel) <= self.view.half_fov - 0.1) & (dist * np.cos(rel) >= self.obj_view.blind_m)
            out[:, k] = (inside * value[None, :]).sum(axis=1)
        return out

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

    def _move_safe(self, safe: np.ndarray, x: float, y: float, yaw: float) -> bool:
        m = self.map
        assert m is not None
        for f in (0.5, 1.0):
            r, c = m.cell(x + f * self.step_size_m * math.cos(yaw), y + f * self.step_size_m * math.sin(yaw))
            if not (0 <= r < m.n and 0 <= c < m.n and safe[r, c]):
                return False
        return True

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
            if nxt != int(Action.MOVE_FORWARD) or self._move_safe(safe, x, y, yaw):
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
        slot = np.full(len(cells), -1)
        slot[keep] = np.arange(len(keep))
        s = slot[inv]
        ok = (s >= 0) & (lat.steps > 0)
        if not ok.any():
            return None
        idx = np.nonzero(ok)[0]
        g = gain[s[idx], lat.k[idx] % self.view.headings]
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
        far = np.nonzero(lat.steps >= max(1, self.p.wander_steps // 2))[0]
        far = far[np.hypot(lat.x[far] - x, lat.y[far] - y) > 1e-6]
        if not len(far):
            return None
        d = np.hypot(lat.x[far] - x, lat.y[far] - y)
        best = far[d >= d.max() - m.p.cell_m]
        i = int(best[int(self.rng.integers(len(best)))])
        self.target = None
        return lat.actions_to(i)


class NbvObjectsParams(NbvParams):
    """``nbv`` with the object-seeking term on (``objects: 1``)."""

    objects: float = Field(1.0, ge=0.0, le=100.0, description="Value per m² of space its detector has not yet scanned (0: plain nbv).")


class NbvObjectsPolicy(NbvPolicy):
    """``nbv`` that also values space its detector has not yet scanned (see the module doc)."""

    Params: ClassVar[type[BaseModel]] = NbvObjectsParams
    default_name: ClassVar[str] = "nbv-objects"
