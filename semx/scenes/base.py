"""What the built-in scene plugins share: catalogue lookup, the agent, motion, the top-down map.

A subclass names its catalogue (:meth:`BulletScene.scene_sets`) and turns a scene id into a
:class:`~semx.scenes.layout.RoomLayout` (:meth:`BulletScene.make_layout`); this class builds it
once per :meth:`load` in a :class:`~semx.scenes.world.BulletWorld` and moves the agent inside it.

Host facts arrive through :class:`~semx.protocols.PluginContext`: ``ctx.camera`` (resolution,
field of view, camera height) and ``ctx.extras`` keys ``step_size_m``, ``rotation_deg``,
``renderer`` and ``domain_randomization`` (a mapping with the fields of
:class:`semx.spec.DomainRandomizationSpec`). ExploreEnv passes them from the run spec.
"""

from __future__ import annotations

import abc
import fnmatch
import math
import re
from typing import Any, Mapping, Sequence

import numpy as np

from semx.errors import SceneNotFoundError, SemxError, did_you_mean
from semx.protocols import Action, CameraIntrinsics, Frame, PluginContext, Pose, TopDownMap
from semx.scenes.layout import GRID_RES, RoomLayout, blocked, path_blocked

DEFAULT_CAMERA = CameraIntrinsics(width=640, height=480, fov_deg=90.0, height_m=1.5)


def resolve_selector(selector: str | Sequence[str], sets: Mapping[str, Sequence[str]], *,
                     id_hint: str | None = None) -> list[str]:
    """Scene ids for set names, ids, globs or comma-separated lists of those (order kept).

    ``sets`` maps set names to ids and must hold ``"all"``, every id of the catalogue. Every
    scene plugin may use it for its ``resolve``. ``id_hint`` ends the message for an unknown
    name (default: ``ids look like <the first id>``). A ``name-7`` for a catalogue id
    ``name-07`` gets that as its did-you-mean; other near names get the closest sets and ids.
    """
    items: list[str] = []
    for part in [selector] if isinstance(selector, str) else list(selector):
        if not isinstance(part, str):
            raise SceneNotFoundError(f"scene selector items must be strings, not {type(part).__name__}")
        items += [s.strip() for s in part.split(",") if s.strip()]
    if not items:
        raise SceneNotFoundError("empty scene selector; give a set name, an id or a glob")
    every = list(sets["all"])
    known = set(every)
    out: list[str] = []
    for item in items:
        if item in sets:
            found = list(sets[item])
        elif item in known:
            found = [item]
        elif any(ch in item for ch in "*?["):
            found = [s for s in every if fnmatch.fnmatchcase(s, item)]
            if not found:
                raise SceneNotFoundError(f"scene glob {item!r} matches no scene; sets: {', '.join(sets)}")
        else:
            m = re.fullmatch(r"(.+)-0*(\d+)", item)
            padded = f"{m.group(1)}-{int(m.group(2)):02d}" if m else ""
            hint = f" (did you mean {padded!r}?)" if padded in known else did_you_mean(item, [*sets, *every])
            raise SceneNotFoundError(
                f"unknown scene {item!r}{hint}; "
                f"sets: {', '.join(sets)}; {id_hint or f'ids look like {every[0]!r}'}"
            )
        out += [s for s in found if s not in out]
    return out


class BulletScene(abc.ABC):
    """Base of the built-in pybullet scenes (see the module docstring)."""

    renderer: str

    def __init__(self, params: Any, ctx: PluginContext):
        from semx.scenes.world import BulletWorld

        self.params = params
        self.ctx = ctx
        extras = dict(ctx.extras or {})
        self.camera = ctx.camera or DEFAULT_CAMERA
        self.step_size = float(extras.get("step_size_m", 0.25))
        self.rotation = math.radians(float(extras.get("rotation_deg", 30.0)))
        self.radius = float(params.agent_radius_m)
        dr = extras.get("domain_randomization") or {}
        if hasattr(dr, "model_dump"):
            dr = dr.model_dump()
        self.dr: dict[str, Any] = dict(dr)
        wanted = params.renderer or extras.get("renderer", "auto")
        if wanted not in ("auto", "tiny", "egl"):
            raise SemxError(f"env.renderer: must be auto, tiny or egl, not {wanted!r}")
        self.world = BulletWorld(self.camera, wanted)
        self.renderer = self.world.renderer
        #: why this renderer (the rule ``auto`` followed, or that it was asked for)
        self.renderer_reason = self.world.choice.reason
        #: one line when ``auto`` fell back to TinyRenderer because EGL failed its self-check
        self.renderer_fallback = self.world.fallback
        self.scene_id: str | None = None
        self.layout: RoomLayout | None = None
        self.base_layout: RoomLayout | None = None
        self.pose = Pose(0.0, 0.0, 0.0)
        self._boxes = np.zeros((0, 4))
        self._reach: np.ndarray | None = None  # fine grid of reachable body centres
        self._free: np.ndarray | None = None
        self._reach_cells: np.ndarray | None = None

    @property
    def segmentation(self) -> bool:
        """Whether frames carry the segmentation channel and ground-truth objects.

        The env turns it off while nothing can read them (no detector or VLM can run), and the
        renderer then skips that channel; see the ``segmentation`` hook in :mod:`semx.protocols`.
        """
        return self.world.segmentation

    @segmentation.setter
    def segmentation(self, on: bool) -> None:
        self.world.segmentation = bool(on)

    # subclasses ----------------------------------------------------------------------------

    @abc.abstractmethod
    def scene_sets(self) -> Mapping[str, Sequence[str]]:
        """Named sets of scene ids (train, val, test, all, ...)."""

    @abc.abstractmethod
    def make_layout(self, scene_id: str) -> RoomLayout:
        """The room layout of ``scene_id`` (deterministic)."""

    @abc.abstractmethod
    def object_classes(self) -> list[str]:
        """Every object class the scenes can show."""

    def paintings(self) -> list[str] | None:
        return None

    def randomize(self, layout: RoomLayout, rng: np.random.Generator) -> RoomLayout:
        """Domain randomisation of one episode; the base class randomises nothing."""
        return layout

    # the Scene protocol ----------------------------------------------------------------------

    def resolve(self, selector: str | Sequence[str]) -> list[str]:
        return resolve_selector(selector, self.scene_sets())

    def load(self, scene_id: str) -> None:
        if scene_id == self.scene_id:
            return
        if scene_id not in set(self.scene_sets()["all"]):
            self.resolve(scene_id)  # raises with a did-you-mean hint
        layout = self.make_layout(scene_id)
        self.world.build(layout, self.paintings())
        self.scene_id = scene_id
        self.base_layout = layout
        self._set_layout(layout)

    def _set_layout(self, layout: RoomLayout) -> None:
        self.layout = layout
        self._boxes = layout.obstacle_boxes()
        free = layout.free_mask(GRID_RES, self.radius + 0.01, self._boxes)
        self._free = free
        self._reach = largest_component(free)
        self._reach_cells = np.argwhere(self._reach)
        if len(self._reach_cells) == 0:
            raise SemxError(f"scene {layout.scene_id!r} has no free floor for the agent")

    def reset(self, seed: int) -> Frame:
        if self.scene_id is None:
            raise SemxError("scene: load(scene_id) must be called before reset()")
        rng = np.random.default_rng(seed)
        if any(bool(v) for v in self.dr.values()):
            assert self.base_layout is not None, "load() sets the base layout with the scene id"
            layout = self.randomize(self.base_layout, rng)
            if layout is not self.layout:
                self._set_layout(layout)
        self.pose = self._sample_pose(rng)
        return self.world.frame(self.pose, False, self.scene_id)

    #: start poses that needed the systematic search after 200 random draws (counted, not an error)
    start_pose_fallbacks = 0

    def _sample_pose(self, rng: np.random.Generator) -> Pose:
        cells = self._reach_cells
        assert cells is not None, "load() finds the reachable cells"
        for _ in range(200):
            r, c = cells[rng.integers(len(cells))]
            x = (c + rng.random()) * GRID_RES
            y = (r + rng.random()) * GRID_RES
            if not blocked(self._boxes, x, y, self.radius):
                return Pose(float(x), float(y), float(rng.uniform(-math.pi, math.pi)))
        # every reachable cell's centre, in order: a pose that is free for the body, or an error
        # (never a start inside an obstacle, which would collide on every move)
        for r, c in cells:
            x, y = (c + 0.5) * GRID_RES, (r + 0.5) * GRID_RES
            if not blocked(self._boxes, x, y, self.radius):
                self.start_pose_fallbacks += 1
                return Pose(float(x), float(y), 0.0)
        raise SemxError(f"scene {self.scene_id!r} has no free floor for the agent's start "
                        f"(radius {self.radius:g} m): every reachable cell is blocked")

    def step(self, action: Action) -> Frame:
        if self.scene_id is None:
            raise SemxError("scene: load(scene_id) and reset() must come before step()")
        action = Action(int(action))
        pose = self.pose
        collided = False
        if action == Action.ROTATE_LEFT:
            pose = Pose(pose.x, pose.y, wrap_angle(pose.yaw + self.rotation))
        elif action == Action.ROTATE_RIGHT:
            pose = Pose(pose.x, pose.y, wrap_angle(pose.yaw - self.rotation))
        elif action == Action.MOVE_FORWARD:
            fx, fy = pose.forward()
            nx, ny = pose.x + fx * self.step_size, pose.y + fy * self.step_size
            if path_blocked(self._boxes, pose.x, pose.y, nx, ny, self.radius):
                collided = True
            else:
                pose = Pose(nx, ny, pose.yaw)
        else:
            raise SemxError("scene.step: the QUERY action does not move the agent; the env handles it")
        self.pose = pose
        return self.world.frame(pose, collided, self.scene_id)

    def set_pose(self, pose: Pose) -> Frame:
        """Put the agent at ``pose`` (for tests and tools); raises when the body would collide."""
        if blocked(self._boxes, pose.x, pose.y, self.radius):
            raise SemxError(f"scene.set_pose: ({pose.x:.2f}, {pose.y:.2f}) is not free for the agent")
        self.pose = pose
        return self.world.frame(pose, False, self.scene_id or "")

    def render_pose(self, pose: Pose) -> Frame:
        """The view from ``pose`` without moving the agent."""
        return self.world.frame(pose, False, self.scene_id or "")

    def top_down(self, cell_size: float | None = None) -> TopDownMap:
        if self.layout is None:
            raise SemxError("scene: load(scene_id) must be called before top_down()")
        res = float(cell_size or self.params.top_down_cell_m)
        layout = self.layout
        fine_reach, fine_free = self._reach, self._free
        assert fine_reach is not None and fine_free is not None, "load() builds the fine grids with the layout"
        rows, cols = layout.grid_shape(res)
        k = res / GRID_RES
        if abs(k - round(k)) < 1e-9:
            # a cell is reachable when the agent's centre can be somewhere inside it (pooled from
            # the fine grid), and occupied when it cannot stand anywhere inside it
            k = int(round(k))
            reach = _pool_any(fine_reach, k, rows, cols)
            occupancy = ~_pool_any(fine_free, k, rows, cols)
        else:  # cell sizes off the fine grid: test cell centres
            free = layout.free_mask(res, self.radius, self._boxes)
            ys = np.clip(((np.arange(rows) + 0.5) * res / GRID_RES).astype(int), 0, fine_reach.shape[0] - 1)
            xs = np.clip(((np.arange(cols) + 0.5) * res / GRID_RES).astype(int), 0, fine_reach.shape[1] - 1)
            reach = free & fine_reach[np.ix_(ys, xs)]
            occupancy = ~free
        reachable = reach & ~occupancy
        objects = [(o.instance_id, o.label, float(o.x), float(o.y)) for o in layout.objects]
        return TopDownMap(occupancy=occupancy, reachable=reachable, origin=(0.0, 0.0), cell_size=res,
                          objects=objects, outline=list(layout.outline))

    def close(self) -> None:
        self.world.close()


def largest_component(mask: np.ndarray) -> np.ndarray:
    """The largest 4-connected component of a boolean grid."""
    import cv2

    if not mask.any():
        empty: np.ndarray = mask.copy()
        return empty
    n, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=4)
    sizes = np.bincount(labels.ravel(), minlength=n)
    sizes[0] = 0
    return np.asarray(labels == int(np.argmax(sizes)))


def _pool_any(mask: np.ndarray, k: int, rows: int, cols: int) -> np.ndarray:
    """``(rows, cols)`` grid: True where any of the k×k fine cells under a coarse cell is True."""
    padded = np.zeros((rows * k, cols * k), dtype=bool)
    r, c = min(mask.shape[0], rows * k), min(mask.shape[1], cols * k)
    padded[:r, :c] = mask[:r, :c]
    return np.asarray(padded.reshape(rows, k, cols, k).any(axis=(1, 3)))


def wrap_angle(a: float) -> float:
    """``a`` in radians, wrapped into [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi
