"""The two map panels of an episode video: the agent's own map, and the scene's ground truth.

The own map is a display-only map rebuilt from the frames' depth and the agent's odometry
(:class:`~semx.perception.mapping.OccupancyMap`, as the frontier baseline and ``env.observe_map``
build theirs), so it exists for every policy, whatever its state holds. It shows the floor seen
within the coverage radius, free space, obstacles, the frontier, the path and the pose. The
ground-truth panel is the scene's top-down map (:class:`~semx.protocols.TopDownMap`): reachable
floor, what blocks, the labelled objects, with the same path and pose. Both are drawn over the
same window of the world, so they can be read side by side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from semx.perception.mapping import FREE, OCCUPIED, OccupancyMap
from semx.protocols import CameraIntrinsics, Frame, Pose, TopDownMap

Window = tuple[float, float, float, float]  # x0, y0, x1, y1 in metres

UNKNOWN_RGB = (58, 58, 64)
FREE_RGB = (150, 150, 156)
SEEN_RGB = (196, 226, 188)
OCCUPIED_RGB = (20, 20, 24)
FRONTIER_RGB = (255, 150, 40)
PATH_RGB = (40, 120, 255)
POSE_RGB = (230, 40, 40)
OBJECT_RGB = (250, 210, 60)


@dataclass(frozen=True)
class _MapParams:
    cell_m: float = 0.1
    extent_m: float = 24.0
    max_range_m: float = 4.0


class DisplayMap:
    """The own map of one episode, for display only (see the module doc)."""

    def __init__(self, camera: CameraIntrinsics, seen_range_m: float = 3.0):
        self.camera = camera
        self.seen_range_m = seen_range_m
        self.map: OccupancyMap | None = None
        self.path: list[tuple[float, float]] = []
        self.pose: Pose | None = None

    def update(self, frame: Frame, collided: bool = False) -> None:
        """Add the frame the agent saw at its pose (and the cell it bumped into, on a collision)."""
        pose = frame.pose
        if self.map is None:
            self.map = OccupancyMap((pose.x, pose.y), _MapParams())
        self.map.integrate(frame, self.camera, seen_range_m=self.seen_range_m)
        if collided:
            step = 0.25
            self.map.mark_blocked(pose.x + step * math.cos(pose.yaw), pose.y + step * math.sin(pose.yaw))
        self.path.append((pose.x, pose.y))
        self.pose = pose


def window_of(truth: TopDownMap | None, path: list[tuple[float, float]], margin_m: float = 0.5) -> Window:
    """The world window the panels show: the scene's map, else the path with 4 m around it."""
    if truth is not None:
        rows, cols = truth.occupancy.shape
        x0, y0 = truth.origin
        return (x0 - margin_m, y0 - margin_m, x0 + cols * truth.cell_size + margin_m,
                y0 + rows * truth.cell_size + margin_m)
    xs = [p[0] for p in path] or [0.0]
    ys = [p[1] for p in path] or [0.0]
    return (min(xs) - 4.0, min(ys) - 4.0, max(xs) + 4.0, max(ys) + 4.0)


class _Canvas:
    """A square image of ``size`` pixels showing ``window`` (north up: +y at the top)."""

    def __init__(self, window: Window, size: int):
        self.size = size
        x0, y0, x1, y1 = window
        side = max(x1 - x0, y1 - y0, 1e-6)
        self.scale = size / side
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        self.x0, self.y0 = cx - side / 2, cy - side / 2
        self.img = np.empty((size, size, 3), dtype=np.uint8)

    def px(self, x: float, y: float) -> tuple[int, int]:
        return int(round((x - self.x0) * self.scale)), int(round(self.size - (y - self.y0) * self.scale))

    def grid(self, origin: tuple[float, float], cell: float, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """Per canvas pixel, the ``(row, col)`` of a grid with ``origin`` and ``cell`` (out of range: -1)."""
        centres = (np.arange(self.size) + 0.5) / self.scale
        xs = self.x0 + centres
        ys = self.y0 + (self.size - (np.arange(self.size) + 0.5)) / self.scale
        cols = np.floor((xs - origin[0]) / cell).astype(int)
        rows = np.floor((ys - origin[1]) / cell).astype(int)
        cols[(cols < 0) | (cols >= shape[1])] = -1
        rows[(rows < 0) | (rows >= shape[0])] = -1
        return rows[:, None].repeat(self.size, 1), cols[None, :].repeat(self.size, 0)

    def paint(self, origin: tuple[float, float], cell: float, layers: list[tuple[np.ndarray, tuple[int, int, int]]],
              background: tuple[int, int, int]) -> None:
        """Fill the canvas from grids: each ``(mask, colour)`` over the ones before."""
        self.img[:] = background
        if not layers:
            return
        rr, cc = self.grid(origin, cell, layers[0][0].shape)
        inside = (rr >= 0) & (cc >= 0)
        for mask, colour in layers:
            hit = np.zeros_like(inside)
            hit[inside] = mask[rr[inside], cc[inside]]
            self.img[hit] = colour

    def path_and_pose(self, path: list[tuple[float, float]], pose: Pose | None) -> None:
        if len(path) > 1:
            pts = np.array([self.px(x, y) for x, y in path], dtype=np.int32)
            cv2.polylines(self.img, [pts], False, PATH_RGB, max(1, self.size // 160), cv2.LINE_AA)
        if pose is not None:
            r = max(4, self.size // 40)
            tip = self.px(pose.x + math.cos(pose.yaw) * r * 1.6 / self.scale, pose.y + math.sin(pose.yaw) * r * 1.6 / self.scale)
            left = self.px(pose.x + math.cos(pose.yaw + 2.5) * r / self.scale, pose.y + math.sin(pose.yaw + 2.5) * r / self.scale)
            right = self.px(pose.x + math.cos(pose.yaw - 2.5) * r / self.scale, pose.y + math.sin(pose.yaw - 2.5) * r / self.scale)
            cv2.fillPoly(self.img, [np.array([tip, left, right], dtype=np.int32)], POSE_RGB, cv2.LINE_AA)


def own_map_image(dmap: DisplayMap, window: Window, size: int) -> np.ndarray:
    """The agent's own map over ``window``: seen floor, free, obstacles, frontier, path, pose."""
    canvas = _Canvas(window, size)
    m = dmap.map
    if m is None:
        canvas.img[:] = UNKNOWN_RGB
        return canvas.img
    layers = [(m.state == FREE, FREE_RGB), (m.seen & (m.state == FREE), SEEN_RGB),
              (m.frontiers(1), FRONTIER_RGB), (m.state == OCCUPIED, OCCUPIED_RGB)]
    canvas.paint(m.origin, m.p.cell_m, layers, UNKNOWN_RGB)
    canvas.path_and_pose(dmap.path, dmap.pose)
    return canvas.img


def truth_map_image(truth: TopDownMap | None, path: list[tuple[float, float]], pose: Pose | None,
                    window: Window, size: int, found: set[int] | None = None) -> np.ndarray:
    """The scene's ground truth over ``window``: reachable floor, what blocks, the objects (those
    in ``found`` filled), path and pose. A scene without a top-down map gives a blank panel."""
    canvas = _Canvas(window, size)
    if truth is None:
        canvas.img[:] = UNKNOWN_RGB
        canvas.path_and_pose(path, pose)
        return canvas.img
    canvas.paint(truth.origin, truth.cell_size, [(~truth.occupancy, FREE_RGB), (truth.reachable, SEEN_RGB),
                                                 (truth.occupancy, OCCUPIED_RGB)], UNKNOWN_RGB)
    r = max(2, size // 100)
    for iid, _label, x, y in truth.objects:
        filled = found is not None and iid in found
        cv2.circle(canvas.img, canvas.px(x, y), r, OBJECT_RGB, -1 if filled else 1, cv2.LINE_AA)
    canvas.path_and_pose(path, pose)
    return canvas.img
