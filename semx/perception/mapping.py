"""From one depth frame to the floor plane: which cells were seen free, which were hit.

Both the coverage metric and the frontier baseline need the same geometry, so it lives here.
The camera is level (no pitch), as in every semx scene: a pixel ``(u, v)`` with z-depth ``d``
back-projects to ``forward = d``, ``left = (cx - u) d / fx``, ``up = (cy - v) d / fy`` in the
camera frame, and to height ``camera.height_m + up`` above the floor.

Per image column the visible floor is found by ray casting along that column's bearing:

* *floor pixels* are those whose back-projected height is below ``floor_tol_m``;
* *obstacle pixels* are the rest with a real return (depth below the far plane), up to
  ``overhead_m`` above the camera (higher returns, such as the ceiling, are ignored);
* along the bearing, floor from the nearest visible floor point out to the nearest obstacle
  (or the farthest floor point, when nothing blocks) is seen, capped at ``max_range_m``.

Floor hidden below the camera (the blind zone in front of the feet) is not seen; floor seen over
a low obstacle still counts through its individual floor pixels.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from semx.protocols import CameraIntrinsics, Frame, Pose


@dataclass
class ColumnRays:
    """One depth frame reduced to its image columns, in the world's floor plane.

    ``bearing`` (radians, world frame) of each kept column; ``floor_near`` and ``floor_far`` the
    horizontal distances (m) of its nearest and farthest floor return (NaN when none);
    ``block`` the horizontal distance of its nearest obstacle return (inf when none);
    ``floor_points`` the world ``(x, y)`` of individual floor returns.
    """

    origin: tuple[float, float]
    bearing: np.ndarray
    floor_near: np.ndarray
    floor_far: np.ndarray
    block: np.ndarray
    floor_points: np.ndarray


@functools.lru_cache(maxsize=64)
def _samples(size: int, most: int) -> np.ndarray:
    """At most ``most`` evenly spaced pixel indices in ``range(size)`` (read-only, shared)."""
    out = np.unique(np.linspace(0, size - 1, min(size, most)).round().astype(int))
    out.setflags(write=False)
    return out


def column_rays(
    depth: np.ndarray,
    pose: Pose,
    camera: CameraIntrinsics,
    *,
    floor_tol_m: float = 0.05,
    overhead_m: float = 0.3,
    max_columns: int = 128,
    max_rows: int = 96,
) -> ColumnRays:
    """Reduce a z-depth frame to per-column floor intervals (see the module doc).

    Returns higher than ``overhead_m`` above the camera (a ceiling, a high shelf) are neither
    floor nor obstacle: the agent passes under them.

    The last few reductions are remembered: a call with the same sampled depths, pose, camera
    and settings returns the same :class:`ColumnRays`, whose arrays are read-only.
    """
    d = np.asarray(depth)
    h, w = d.shape
    cols, rows = _samples(w, max_columns), _samples(h, max_rows)
    # every pixel when the frame is no larger than the samples (the CPU configurations' 128×96)
    sub = (d if (len(rows), len(cols)) == (h, w) else d[np.ix_(rows, cols)]).astype(np.float64)
    # the coverage meter, the agent's own map and a planner's map each reduce the same frame:
    # the same samples from the same pose give the same rays
    key = (pose, camera, floor_tol_m, overhead_m, w, h, max_columns, max_rows)
    for k_, sub_, rays_ in _RECENT:
        if k_ == key and np.array_equal(sub_, sub):
            return rays_
    rays = _column_rays(sub, rows, cols, w, h, pose, camera, floor_tol_m, overhead_m)
    _RECENT.append((key, sub, rays))
    del _RECENT[:-_RECENT_SIZE]
    return rays


#: the last few reductions of :func:`column_rays` (their arrays are read-only)
_RECENT: list[tuple[tuple[Any, ...], np.ndarray, ColumnRays]] = []
_RECENT_SIZE = 4


def _column_rays(sub: np.ndarray, rows: np.ndarray, cols: np.ndarray, w: int, h: int, pose: Pose,
                 camera: CameraIntrinsics, floor_tol_m: float, overhead_m: float) -> ColumnRays:
    # the frame may have been rendered at another size than the intrinsics say: rescale
    k = camera.resized(w, h)
    fx, fy, cx, cy = k.fx, k.fy, k.cx, k.cy
    u = cols[None, :].astype(np.float64)
    v = rows[:, None].astype(np.float64)
    valid = np.isfinite(sub) & (sub > camera.near * 0.5) & (sub < camera.far * 0.999)
    left = (cx - u) * sub / fx
    up = (cy - v) * sub / fy
    height = camera.height_m + up
    r = np.hypot(sub, left)
    floor = valid & (height <= floor_tol_m)
    obstacle = valid & ~floor & (height <= camera.height_m + overhead_m)
    inf = np.inf
    floor_near = np.where(floor, r, inf).min(axis=0)
    floor_far = np.where(floor, r, -inf).max(axis=0)
    floor_near[~np.isfinite(floor_near)] = np.nan
    floor_far[~np.isfinite(floor_far)] = np.nan
    block = np.where(obstacle, r, inf).min(axis=0)
    bearing = pose.yaw + np.arctan2(cx - cols.astype(np.float64), fx)
    # world coordinates of every floor return
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    fwd_f = sub[floor]
    left_f = left[floor]
    px = pose.x + c * fwd_f - s * left_f
    py = pose.y + s * fwd_f + c * left_f
    rays = ColumnRays(
        origin=(pose.x, pose.y),
        bearing=bearing,
        floor_near=floor_near,
        floor_far=floor_far,
        block=block,
        floor_points=np.stack([px, py], axis=1) if px.size else np.zeros((0, 2)),
    )
    for a in (rays.bearing, rays.floor_near, rays.floor_far, rays.block, rays.floor_points):
        a.setflags(write=False)  # shared by every caller that reduces the same frame
    return rays


def _sample_segments(
    origin: tuple[float, float], bearing: np.ndarray, r0: np.ndarray, r1: np.ndarray, step: float
) -> np.ndarray:
    """World points every ``step`` metres along each bearing between ``r0`` and ``r1``."""
    ok = np.isfinite(r0) & np.isfinite(r1) & (r1 > r0)
    if not ok.any():
        return np.zeros((0, 2))
    b, a, z = bearing[ok], r0[ok], r1[ok]
    n = np.ceil((z - a) / step).astype(int) + 1
    idx = np.repeat(np.arange(len(b)), n)
    # 0, 1, …, n_i − 1 along each ray, without a Python loop over the columns
    offs = (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)) * step
    dist = np.minimum(a[idx] + offs, z[idx])
    return np.stack(
        [origin[0] + dist * np.cos(b[idx]), origin[1] + dist * np.sin(b[idx])], axis=1
    )


def seen_floor_points(rays: ColumnRays, max_range_m: float, step: float) -> np.ndarray:
    """World ``(x, y)`` points of floor seen within ``max_range_m`` (dense along each column)."""
    end = np.minimum(np.nan_to_num(rays.floor_far, nan=-1.0), rays.block)
    end = np.minimum(end, max_range_m)
    seg = _sample_segments(rays.origin, rays.bearing, rays.floor_near, end, step)
    pts = rays.floor_points
    if len(pts):
        near = np.hypot(pts[:, 0] - rays.origin[0], pts[:, 1] - rays.origin[1]) <= max_range_m
        pts = pts[near]
    return np.concatenate([seg, pts], axis=0) if len(pts) else seg


def free_and_hit_points(
    rays: ColumnRays, max_range_m: float, step: float
) -> tuple[np.ndarray, np.ndarray]:
    """Points of free space from the camera out to the first return, and the obstacle hits.

    This is what an occupancy-grid mapper needs: unlike :func:`seen_floor_points` it treats the
    blind zone under the camera as free (the agent stands there), and stops at the first
    obstacle. Columns with no return at all (looking into the far plane) are free to the range.
    """
    far = np.where(np.isfinite(rays.floor_far), rays.floor_far, max_range_m)
    end = np.minimum(np.minimum(far, rays.block), max_range_m)
    zero = np.zeros_like(end)
    free = _sample_segments(rays.origin, rays.bearing, zero, end, step)
    hit_mask = np.isfinite(rays.block) & (rays.block <= max_range_m)
    b, r = rays.bearing[hit_mask], rays.block[hit_mask]
    hits = np.stack(
        [rays.origin[0] + r * np.cos(b), rays.origin[1] + r * np.sin(b)], axis=1
    ) if len(b) else np.zeros((0, 2))
    return free, hits


#: cell states of :class:`OccupancyMap`
UNKNOWN, FREE, OCCUPIED = 0, 1, 2


def dilate(mask: np.ndarray, eight: bool = True) -> np.ndarray:
    """``mask`` grown by one cell (4- or 8-connected)."""
    out: np.ndarray = mask.copy()
    out[1:, :] |= mask[:-1, :]
    out[:-1, :] |= mask[1:, :]
    out[:, 1:] |= mask[:, :-1]
    out[:, :-1] |= mask[:, 1:]
    if eight:
        out[1:, 1:] |= mask[:-1, :-1]
        out[:-1, :-1] |= mask[1:, 1:]
        out[1:, :-1] |= mask[:-1, 1:]
        out[:-1, 1:] |= mask[1:, :-1]
    return out


def integrate_step(m: OccupancyMap, frame: Frame, camera: CameraIntrinsics, *, ahead_m: float, moved: bool,
                   collided: bool) -> None:
    """One step of an agent's own map: a blocked move marks the cell ``ahead_m`` in front of the
    agent occupied (its frame is the one of the step before); otherwise a frame that moved (not a
    query's repeat) is integrated."""
    pose = frame.pose
    if collided:
        m.mark_blocked(pose.x + ahead_m * math.cos(pose.yaw), pose.y + ahead_m * math.sin(pose.yaw))
    elif moved:
        m.integrate(frame, frame.camera or camera)


class OccupancyMap:
    """A square occupancy grid in world coordinates, built from what the agent has seen.

    ``params`` is anything with ``cell_m``, ``extent_m`` (side of the square, centred on
    ``centre``) and ``max_range_m`` (depth used for mapping), e.g. the frontier baseline's params."""

    def __init__(self, centre: tuple[float, float], params: Any):
        self.p = params
        n = int(math.ceil(params.extent_m / params.cell_m))
        self.n = n
        self.origin = (centre[0] - n * params.cell_m / 2, centre[1] - n * params.cell_m / 2)
        self.state = np.zeros((n, n), dtype=np.uint8)  # UNKNOWN / FREE (passable) / OCCUPIED
        self.seen = np.zeros((n, n), dtype=bool)  # floor actually seen (what coverage counts)
        self.ignored = np.zeros((n, n), dtype=bool)  # frontier cells given up on

    def cell(self, x: float, y: float) -> tuple[int, int]:
        return (
            int(math.floor((y - self.origin[1]) / self.p.cell_m)),
            int(math.floor((x - self.origin[0]) / self.p.cell_m)),
        )

    def centre(self, rc: tuple[int, int]) -> tuple[float, float]:
        return (
            self.origin[0] + (rc[1] + 0.5) * self.p.cell_m,
            self.origin[1] + (rc[0] + 0.5) * self.p.cell_m,
        )

    def _cells(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not len(pts):
            return np.zeros(0, int), np.zeros(0, int)
        rows = np.floor((pts[:, 1] - self.origin[1]) / self.p.cell_m).astype(int)
        cols = np.floor((pts[:, 0] - self.origin[0]) / self.p.cell_m).astype(int)
        ok = (rows >= 0) & (rows < self.n) & (cols >= 0) & (cols < self.n)
        return rows[ok], cols[ok]

    def integrate(self, frame: Frame, camera: CameraIntrinsics, seen_range_m: float | None = None) -> None:
        """Add a depth frame: free and occupied cells out to ``max_range_m``, seen floor out to
        ``seen_range_m`` (``max_range_m`` when None)."""
        rays = column_rays(frame.depth, frame.pose, camera)
        free, hits = free_and_hit_points(rays, self.p.max_range_m, step=self.p.cell_m * 0.5)
        seen_range = self.p.max_range_m if seen_range_m is None else seen_range_m
        r, c = self._cells(seen_floor_points(rays, seen_range, step=self.p.cell_m * 0.5))
        self.seen[r, c] = True
        r, c = self._cells(free)
        # free space never erases an obstacle seen before: occupied cells are sticky
        known_occ = self.state[r, c] == OCCUPIED
        self.state[r[~known_occ], c[~known_occ]] = FREE
        r, c = self._cells(hits)
        self.state[r, c] = OCCUPIED
        ar, ac = self.cell(frame.pose.x, frame.pose.y)
        if 0 <= ar < self.n and 0 <= ac < self.n:
            self.state[ar, ac] = FREE  # the agent stands there

    def mark_blocked(self, x: float, y: float) -> None:
        r, c = self.cell(x, y)
        if 0 <= r < self.n and 0 <= c < self.n:
            self.state[r, c] = OCCUPIED

    def frontiers(self, min_cells: int) -> np.ndarray:
        """Seen floor cells with an unseen 4-neighbour, in regions of at least ``min_cells`` cells.

        "Unseen" includes the blind zone at the agent's feet that the rays pass over: floor
        only counts as explored once it was in view, as the coverage metric counts it.
        """
        free = self.seen & (self.state == FREE)
        unknown = ~self.seen & (self.state != OCCUPIED)
        front: np.ndarray = free & dilate(unknown, eight=False) & ~self.ignored
        if min_cells <= 1 or not front.any():
            return front
        keep: np.ndarray = np.zeros_like(front)
        seen = np.zeros_like(front)
        for r0, c0 in zip(*np.nonzero(front)):
            if seen[r0, c0]:
                continue
            stack, comp = [(r0, c0)], []
            seen[r0, c0] = True
            while stack:
                r, c = stack.pop()
                comp.append((r, c))
                for dr in (-1, 0, 1):
                    for dc in (-1, 0, 1):
                        rr, cc = r + dr, c + dc
                        if 0 <= rr < self.n and 0 <= cc < self.n and front[rr, cc] and not seen[rr, cc]:
                            seen[rr, cc] = True
                            stack.append((rr, cc))
            if len(comp) >= min_cells:
                rs, cs = zip(*comp)
                keep[list(rs), list(cs)] = True
        return keep
