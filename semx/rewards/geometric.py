"""The geometric-features layer: reward keypoints at positions not seen before this episode.

``mode: pixel`` is the paper's method exactly (Section 3.1.1). A binary ``feature_map`` the size
of the frame starts at zero; at step t, ``C_t`` counts the unique keypoints ``(x_i, y_i)`` whose
``feature_map[y_i, x_i]`` is 0, then marks them. The term is ``r_geom = C_t / normalizer``.

``mode: world`` goes beyond the paper. Each keypoint is back-projected with its depth and the
agent's pose to a 3-D point, quantised to a voxel of ``voxel_m``; ``C_t`` counts voxels not yet
in the episode's voxel set. Turning in place re-images the same surfaces at new pixel positions,
which pixel mode rewards and world mode does not.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from semx.config.base import PluginParams
from semx.errors import SemxError
from semx.perception.keypoints import KeypointExtractor
from semx.protocols import CameraIntrinsics, Frame, LayerOutput, PluginContext, Pose, StepContext


class PixelNovelty:
    """The paper's binary feature map: counts keypoints at not-yet-marked pixels, then marks."""

    def __init__(self) -> None:
        self.feature_map: np.ndarray | None = None

    def reset(self) -> None:
        self.feature_map = None

    def update(self, points: np.ndarray, shape: tuple[int, int]) -> int:
        """``C_t`` for ``points`` (``(N, 2)`` of ``(x, y)``) in a frame of ``shape = (H, W)``."""
        h, w = shape
        if self.feature_map is None:
            self.feature_map = np.zeros((h, w), dtype=bool)
        elif self.feature_map.shape != (h, w):
            raise SemxError(
                f"geometric: frame size changed within an episode ({self.feature_map.shape} -> {(h, w)})"
            )
        if len(points) == 0:
            return 0
        xy = np.rint(np.asarray(points, dtype=np.float64)).astype(np.int64)
        xs = np.clip(xy[:, 0], 0, w - 1)
        ys = np.clip(xy[:, 1], 0, h - 1)
        flat = np.unique(ys * w + xs)  # "for each unique key-point"
        fm = self.feature_map.reshape(-1)
        new = flat[~fm[flat]]
        fm[new] = True
        return int(new.size)

    @property
    def marked(self) -> int:
        return 0 if self.feature_map is None else int(self.feature_map.sum())


class VoxelNovelty:
    """A set of occupied world voxels; counts voxels not yet in the set, then adds them."""

    def __init__(self, voxel_m: float) -> None:
        self.voxel_m = float(voxel_m)
        self.voxels: set[tuple[int, int, int]] = set()

    def reset(self) -> None:
        self.voxels = set()

    def update(self, points_world: np.ndarray) -> int:
        if len(points_world) == 0:
            return 0
        keys = np.unique(np.floor(np.asarray(points_world) / self.voxel_m).astype(np.int64), axis=0)
        new = 0
        for key in map(tuple, keys.tolist()):
            if key not in self.voxels:
                self.voxels.add(key)
                new += 1
        return new

    @property
    def marked(self) -> int:
        return len(self.voxels)


def back_project(
    points: np.ndarray, depth: np.ndarray, camera: CameraIntrinsics, pose: Pose, max_depth_m: float
) -> np.ndarray:
    """World ``(x, y, z)`` of keypoints ``(N, 2)`` using z-depth, a level camera and ``pose``.

    Camera frame: u right, v down, z forward along the heading. ``pose.yaw = 0`` looks along +x
    and positive yaw turns left; the camera sits at ``(pose.x, pose.y, camera.height_m)``.
    Keypoints whose depth is invalid, at or beyond ``camera.far`` or beyond ``max_depth_m`` are
    dropped (they lie on empty space).
    """
    if len(points) == 0:
        return np.zeros((0, 3))
    h, w = depth.shape[:2]
    xy = np.rint(np.asarray(points, dtype=np.float64)).astype(np.int64)
    u = np.clip(xy[:, 0], 0, w - 1)
    v = np.clip(xy[:, 1], 0, h - 1)
    # Intrinsics follow the frame actually given (the camera's fov, the frame's size).
    k = camera.resized(w, h)
    fx, fy, cx, cy = k.fx, k.fy, k.cx, k.cy
    z = depth[v, u].astype(np.float64)
    ok = np.isfinite(z) & (z > 0) & (z < min(camera.far * 0.999, max_depth_m))
    u, v, z = u[ok], v[ok], z[ok]
    right = (u - cx) * z / fx
    down = (v - cy) * z / fy
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    # forward = (c, s, 0); left = (-s, c, 0); up = (0, 0, 1)
    wx = pose.x + z * c + right * s
    wy = pose.y + z * s - right * c
    wz = camera.height_m - down
    return np.stack([wx, wy, wz], axis=1)


class GeometricLayer:
    """``r_geom = C_t / normalizer``, with ``C_t`` the newly marked keypoint positions."""

    class Params(PluginParams):
        mode: Literal["pixel", "world"] = Field(
            "pixel",
            description="`pixel`: the paper's binary feature map over frame pixels; `world`: "
            "voxels of back-projected keypoints (turning in place earns nothing new).",
        )
        detector: Literal["orb", "fast", "gftt", "sift"] = Field(
            "orb", description="OpenCV keypoint detector."
        )
        max_features: int = Field(500, ge=1, le=100_000, description="Keypoints kept per frame (strongest first).")
        fast_threshold: int = Field(20, ge=1, le=255, description="FAST intensity threshold (detector: fast).")
        normalizer: float | None = Field(
            None,
            gt=0.0,
            description="r_geom = C_t / normalizer; null uses max_features, so r_geom is in [0, 1].",
        )
        voxel_m: float = Field(0.25, gt=0.0, le=5.0, description="Voxel edge in metres (mode: world).")
        max_depth_m: float = Field(
            10.0, gt=0.0, le=1000.0, description="Keypoints deeper than this are ignored (mode: world)."
        )

    requires: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, params: GeometricLayer.Params, ctx: PluginContext | None = None):
        self.params = params
        self.ctx = ctx or PluginContext()
        self.extract = KeypointExtractor(params.detector, params.max_features, params.fast_threshold)
        self.normalizer = float(params.normalizer or params.max_features)
        self._pixels = PixelNovelty()
        self._voxels = VoxelNovelty(params.voxel_m)
        self._total = 0

    def reset(self) -> None:
        self._pixels.reset()
        self._voxels.reset()
        self._total = 0

    def _camera(self, frame: Frame) -> CameraIntrinsics:
        cam = frame.camera or self.ctx.camera
        if cam is None:
            raise SemxError(
                "reward layer 'geometric': params.mode 'world' needs camera intrinsics "
                "(Frame.camera or PluginContext.camera); neither was given"
            )
        return cam

    def score(self, step: StepContext) -> LayerOutput:
        frame = step.frame
        points = self.extract(frame.rgb)
        if self.params.mode == "pixel":
            new = self._pixels.update(points, frame.rgb.shape[:2])
        else:
            world = back_project(points, frame.depth, self._camera(frame), frame.pose, self.params.max_depth_m)
            new = self._voxels.update(world)
        self._total += new
        return LayerOutput(
            value=new / self.normalizer,
            metrics={"keypoints": float(len(points)), "new": float(new), "total": float(self._total)},
        )
