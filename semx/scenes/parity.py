"""TinyRenderer and EGL compared on the same rooms and poses: what the agent and the rewards read.

:func:`render_poses` renders rooms from seeded start poses with one renderer; :func:`compare`
puts two such lists side by side: per frame the median depth difference, the share of equal
segmentation pixels, the ORB keypoint counts (the geometric reward's detector, at its default
500 features) and the RGB mean absolute difference. ``tests/scenes/test_render_parity.py``
bounds them; ``benchmarks/render_parity.py`` prints them for any rooms.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from semx.perception.keypoints import KeypointExtractor
from semx.protocols import CameraIntrinsics, Frame, PluginContext


def render_poses(renderer: str, rooms: Sequence[str], poses: int, camera: CameraIntrinsics,
                 domain_randomization: dict[str, Any] | None = None) -> tuple[list[Frame], list[float]]:
    """The reset frames of ``poses`` seeds (0, 1, ...) in each room, and each reset's seconds."""
    from semx.scenes.rooms import RoomsParams, RoomsScene

    extras: dict[str, Any] = {"renderer": renderer}
    if domain_randomization:
        extras["domain_randomization"] = dict(domain_randomization)
    scene = RoomsScene(RoomsParams(), PluginContext(camera=camera, extras=extras))
    if scene.renderer != renderer:
        scene.close()
        raise RuntimeError(f"renderer {renderer!r} asked for, {scene.renderer!r} started")
    frames, seconds = [], []
    try:
        for room in rooms:
            scene.load(room)
            for seed in range(poses):
                start = time.perf_counter()
                frames.append(scene.reset(seed))
                seconds.append(time.perf_counter() - start)
    finally:
        scene.close()
    return frames, seconds




@dataclass(frozen=True)
class Parity:
    """Per-frame comparison of two renders of the same poses (``a`` the reference)."""

    scene_ids: list[str]
    depth_median_m: np.ndarray  # median |depth_a − depth_b| per frame
    seg_equal: np.ndarray  # share of pixels with the same instance id
    orb_a: np.ndarray
    orb_b: np.ndarray
    rgb_mad: np.ndarray  # mean |rgb_a − rgb_b| per frame, grey levels

    @property
    def orb_rel(self) -> np.ndarray:
        """``|b − a| / a`` per frame (``a`` at least 1)."""
        rel: np.ndarray = np.abs(self.orb_b - self.orb_a) / np.maximum(1, self.orb_a)
        return rel

    def summary(self) -> str:
        rel = self.orb_rel
        return (f"{len(rel)} frames: ORB counts within 15 % on {int((rel <= 0.15).sum())} "
                f"(median relative difference {100 * np.median(rel):.1f} %, largest {100 * rel.max():.1f} %); "
                f"RGB {self.rgb_mad.mean():.1f} grey levels on average; segmentation equal on "
                f"{100 * self.seg_equal.mean():.2f} % of pixels; median depth difference at most "
                f"{1000 * self.depth_median_m.max():.2f} mm")


def compare(a: Sequence[Frame], b: Sequence[Frame]) -> Parity:
    if len(a) != len(b):
        raise ValueError(f"{len(a)} frames against {len(b)}")
    orb = KeypointExtractor("orb", 500)  # the geometric reward's default detector
    return Parity(
        scene_ids=[f.scene_id for f in a],
        depth_median_m=np.array([float(np.median(np.abs(x.depth - y.depth))) for x, y in zip(a, b)]),
        seg_equal=np.array([float((x.seg == y.seg).mean()) for x, y in zip(a, b)]),
        orb_a=np.array([len(orb(x.rgb)) for x in a]),
        orb_b=np.array([len(orb(y.rgb)) for y in b]),
        rgb_mad=np.array([float(np.abs(x.rgb.astype(int) - y.rgb.astype(int)).mean()) for x, y in zip(a, b)]),
    )
