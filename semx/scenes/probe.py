"""What each renderer on this machine does with a real room: ``semx doctor``'s renderer rows.

Every renderer that starts here renders the same furnished room (``living_room-01``) from the
same poses; the report gives its rate, whether it passed its self-check, and whether what the
agent reads (depth, segmentation) matches TinyRenderer's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from semx.errors import SemxError
from semx.protocols import CameraIntrinsics, Frame, Pose
from semx.scenes import rendering

PROBE_ROOM = "living_room-01"


@dataclass(frozen=True)
class RendererReport:
    name: str  # "tiny" | "egl"
    ok: bool  # it started and passed its self-check
    detail: str  # the device, or why it did not start
    ms_per_frame: float = float("nan")
    matches: bool | None = None  # depth and segmentation agree with TinyRenderer's (None: not compared)
    match_detail: str = ""


def _poses(world: object) -> list[Pose]:
    from semx.scenes.layout import GRID_RES, RoomLayout

    layout: RoomLayout = world.layout  # type: ignore[attr-defined]
    free = layout.free_mask(GRID_RES, 0.2, layout.obstacle_boxes())
    cells = np.argwhere(free)
    rng = np.random.default_rng(0)
    picks = cells[rng.choice(len(cells), size=4, replace=False)]
    return [Pose(float((c + 0.5) * GRID_RES), float((r + 0.5) * GRID_RES), float(rng.uniform(-np.pi, np.pi)))
            for r, c in picks]


def _render(name: str, camera: CameraIntrinsics, repeats: int) -> tuple[RendererReport, list[Frame]]:
    from semx.scenes.generator import generate
    from semx.scenes.world import BulletWorld

    try:
        world = BulletWorld(camera, name)
    except SemxError as err:
        return RendererReport(name, False, str(err)), []
    try:
        world.build(generate(PROBE_ROOM))
        poses = _poses(world)
        frames = [world.frame(p, False, PROBE_ROOM) for p in poses]
        t0 = time.perf_counter()
        for _ in range(repeats):
            for p in poses:
                world.frame(p, False, PROBE_ROOM)
        ms = (time.perf_counter() - t0) / (repeats * len(poses)) * 1000
        detail = world.choice.device or "pybullet TinyRenderer (CPU)"
        if world.renderer == "egl":
            detail += "; shadow pass off" if rendering.shadow_pass_off() else "; shadow pass on"
        return RendererReport(name, True, detail, ms), frames
    finally:
        world.close()


def probe_renderers(width: int = 320, height: int = 240, repeats: int = 3) -> list[RendererReport]:
    """A report per renderer (TinyRenderer, EGL) at ``width``×``height``."""
    camera = CameraIntrinsics(width=width, height=height, fov_deg=90.0, height_m=1.5)
    tiny, reference = _render("tiny", camera, repeats)
    out = [tiny]
    egl, frames = _render("egl", camera, repeats)
    if egl.ok and reference:
        depth = max(float(np.median(np.abs(a.depth - b.depth))) for a, b in zip(reference, frames))
        seg = float(np.mean([(a.seg == b.seg).mean() for a, b in zip(reference, frames)]))
        matches = depth <= 0.01 and seg >= 0.99
        egl = RendererReport(egl.name, True, egl.detail, egl.ms_per_frame, matches,
                             f"depth median difference ≤ {100 * depth:.1f} cm, segmentation {100 * seg:.1f} % equal")
    out.append(egl)
    return out


def auto_choices(sizes: tuple[tuple[int, int], ...] = ((640, 480), (320, 240), (128, 96))) -> list[str]:
    """What ``auto`` picks here at each size, as ``"640x480: <reason>"`` lines."""
    return [f"{w}x{h}: {rendering.resolve_auto(w, h).reason}" for w, h in sizes]
