"""The geometry of a room, independent of any simulator: footprint, walls, placed objects.

A :class:`RoomLayout` is plain data. :mod:`semx.scenes.generator` draws one from a scene id;
:mod:`semx.scenes.world` builds it in pybullet. Collision checking and the top-down map are
computed here, in 2-D, from the same boxes the world renders, so they agree exactly.

Frame: x and y on the floor in metres, z up; the room's bounding box starts at (0, 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

WALL_THICKNESS = 0.2  # collision thickness of a wall box, outside the footprint
GRID_RES = 0.05  # resolution of the free-space grid used while generating


@dataclass(frozen=True)
class Placed:
    """One object instance. ``(x, y)`` is its footprint centre, ``z`` the height of its base.

    ``yaw`` is a multiple of π/2 for furniture (their footprints stay axis-aligned); the object's
    local front (+y) then points along ``(-sin yaw, cos yaw)``.
    """

    instance_id: int
    label: str
    x: float
    y: float
    z: float
    yaw: float
    size: tuple[float, float, float]  # width (local x), depth (local y), height
    color: tuple[float, float, float]
    blocks: bool
    support: int = -1  # instance id of the object it rests on
    variant: int = 0  # e.g. which painting

    @property
    def half_extents_xy(self) -> tuple[float, float]:
        w, d = self.size[0] / 2.0, self.size[1] / 2.0
        c, s = abs(math.cos(self.yaw)), abs(math.sin(self.yaw))
        return w * c + d * s, w * s + d * c

    @property
    def aabb(self) -> tuple[float, float, float, float]:
        hx, hy = self.half_extents_xy
        return self.x - hx, self.y - hy, self.x + hx, self.y + hy

    @property
    def top(self) -> float:
        return self.z + self.size[2]


@dataclass
class RoomLayout:
    scene_id: str
    room_type: str
    rects: list[tuple[float, float, float, float]]  # union = floor footprint
    outline: list[tuple[float, float]]  # counter-clockwise polygon
    objects: list[Placed] = field(default_factory=list)
    wall_height: float = 2.6
    floor_texture: str = "wood_1"
    wall_texture: str = "drywall_1"
    ceiling_texture: str = "ceiling_tiles_1"
    light_direction: tuple[float, float, float] = (0.4, 0.3, 1.0)

    @classmethod
    def probe(cls) -> RoomLayout:
        """A small furnished room for renderer self-checks: 2.4 m × 2 m, one textured cabinet
        against the far wall (seen from (0.6, 1.0) looking along +x)."""
        cabinet = Placed(0, "cabinet", 2.05, 1.0, 0.0, math.pi / 2, (0.8, 0.5, 0.9), (0.45, 0.3, 0.2), True)
        return cls(scene_id="probe", room_type="kitchen", rects=[(0.0, 0.0, 2.4, 2.0)],
                   outline=[(0.0, 0.0), (2.4, 0.0), (2.4, 2.0), (0.0, 2.0)], objects=[cabinet])

    # geometry ------------------------------------------------------------------------------

    @property
    def extent(self) -> tuple[float, float]:
        xs = [r[2] for r in self.rects]
        ys = [r[3] for r in self.rects]
        return max(xs), max(ys)

    def floor_area(self) -> float:
        return float(self.floor_mask(GRID_RES).sum() * GRID_RES**2)

    def inside(self, x: float, y: float) -> bool:
        return any(r[0] <= x <= r[2] and r[1] <= y <= r[3] for r in self.rects)

    def walls(self) -> list[tuple[tuple[float, float], tuple[float, float], tuple[float, float]]]:
        """``(start, end, inward normal)`` of every wall segment of the outline."""
        out = []
        n = len(self.outline)
        for i in range(n):
            (x0, y0), (x1, y1) = self.outline[i], self.outline[(i + 1) % n]
            length = math.hypot(x1 - x0, y1 - y0)
            nx, ny = -(y1 - y0) / length, (x1 - x0) / length  # left of a CCW edge is inside
            out.append(((x0, y0), (x1, y1), (nx, ny)))
        return out

    def wall_boxes(self) -> np.ndarray:
        """Axis-aligned collision boxes ``[x0, y0, x1, y1]`` of the walls, outside the floor."""
        boxes = []
        t = WALL_THICKNESS
        for (x0, y0), (x1, y1), (nx, ny) in self.walls():
            bx0, bx1 = sorted((x0, x1))
            by0, by1 = sorted((y0, y1))
            if abs(nx) > 0.5:  # vertical wall; the box lies opposite the inward normal
                boxes.append([bx0 - t if nx > 0 else bx0, by0 - t, bx0 if nx > 0 else bx0 + t, by1 + t])
            else:
                boxes.append([bx0 - t, by0 - t if ny > 0 else by0, bx1 + t, by0 if ny > 0 else by0 + t])
        return np.asarray(boxes, dtype=np.float64)

    def obstacle_boxes(self) -> np.ndarray:
        """Walls and every blocking object, as ``[x0, y0, x1, y1]`` rows."""
        objs = [o.aabb for o in self.objects if o.blocks]
        if not objs:
            return self.wall_boxes()
        return np.vstack([self.wall_boxes(), np.asarray(objs, dtype=np.float64)])

    # grids ---------------------------------------------------------------------------------

    def grid_shape(self, res: float) -> tuple[int, int]:
        ex, ey = self.extent
        return int(math.ceil(ey / res)), int(math.ceil(ex / res))

    def floor_mask(self, res: float) -> np.ndarray:
        rows, cols = self.grid_shape(res)
        ys = (np.arange(rows) + 0.5) * res
        xs = (np.arange(cols) + 0.5) * res
        mask = np.zeros((rows, cols), dtype=bool)
        for x0, y0, x1, y1 in self.rects:
            mask |= ((ys >= y0) & (ys <= y1))[:, None] & ((xs >= x0) & (xs <= x1))[None, :]
        return mask

    def free_mask(self, res: float, radius: float, boxes: np.ndarray | None = None) -> np.ndarray:
        """Cells whose centre can hold the agent's body centre (exact distance test to boxes)."""
        rows, cols = self.grid_shape(res)
        ys = (np.arange(rows) + 0.5) * res
        xs = (np.arange(cols) + 0.5) * res
        px, py = np.meshgrid(xs, ys)
        free = self.floor_mask(res)
        b = self.obstacle_boxes() if boxes is None else boxes
        for x0, y0, x1, y1 in b:
            dx = np.maximum(np.maximum(x0 - px, 0.0), px - x1)
            dy = np.maximum(np.maximum(y0 - py, 0.0), py - y1)
            free &= dx * dx + dy * dy >= radius * radius
        return free

    def with_objects(self, objects: list[Placed]) -> RoomLayout:
        return replace(self, objects=list(objects))


def blocked(boxes: np.ndarray, x: float, y: float, radius: float) -> bool:
    """True when a disc of ``radius`` at ``(x, y)`` overlaps any box."""
    dx = np.maximum(np.maximum(boxes[:, 0] - x, 0.0), x - boxes[:, 2])
    dy = np.maximum(np.maximum(boxes[:, 1] - y, 0.0), y - boxes[:, 3])
    return bool(np.any(dx * dx + dy * dy < radius * radius))


def path_blocked(boxes: np.ndarray, x0: float, y0: float, x1: float, y1: float, radius: float,
                 step: float = 0.05) -> bool:
    """True when the disc sweeping from ``(x0, y0)`` to ``(x1, y1)`` touches a box."""
    n = max(1, int(math.ceil(math.hypot(x1 - x0, y1 - y0) / step)))
    t = np.linspace(0.0, 1.0, n + 1)[1:]
    xs = x0 + (x1 - x0) * t
    ys = y0 + (y1 - y0) * t
    dx = np.maximum(np.maximum(boxes[None, :, 0] - xs[:, None], 0.0), xs[:, None] - boxes[None, :, 2])
    dy = np.maximum(np.maximum(boxes[None, :, 1] - ys[:, None], 0.0), ys[:, None] - boxes[None, :, 3])
    return bool(np.any(dx * dx + dy * dy < radius * radius))


def rect_outline(x1: float, y1: float) -> list[tuple[float, float]]:
    return [(0.0, 0.0), (x1, 0.0), (x1, y1), (0.0, y1)]
