"""``test-boxes``: a small room with a few coloured boxes, for fast tests of everything above scenes.

Same contract as ``rooms`` (catalogue, sets, Frame, top-down map), built from the same pieces,
at a fraction of the cost: four 4 m × 4 m rooms, 6–8 boxes each, meant to run at 64×48.
"""

from __future__ import annotations

import zlib
from typing import Literal, Mapping, Sequence

import numpy as np
from pydantic import Field

from semx.config.base import PluginParams
from semx.protocols import PluginContext
from semx.scenes.base import BulletScene
from semx.scenes.layout import Placed, RoomLayout, rect_outline

BOX_CLASSES = {
    "red_box": (0.85, 0.15, 0.15), "green_box": (0.2, 0.7, 0.25), "blue_box": (0.2, 0.35, 0.85),
    "yellow_box": (0.95, 0.8, 0.15), "purple_box": (0.6, 0.25, 0.7), "white_box": (0.92, 0.92, 0.9),
}
SCENE_IDS = [f"boxes-{i:02d}" for i in range(1, 5)]


class TestBoxesParams(PluginParams):
    size_m: float = Field(4.0, ge=2.0, le=10.0, description="Side of the square room, metres.")
    boxes: int = Field(7, ge=0, le=20, description="Boxes per room.")
    agent_radius_m: float = Field(0.2, gt=0.0, le=0.5, description="Agent body radius, metres.")
    renderer: Literal["auto", "tiny", "egl"] | None = Field(
        None, description="Renderer; null takes `env.renderer` from the host (else auto)."
    )
    top_down_cell_m: float = Field(0.25, gt=0.0, le=2.0, description="Cell size of the top-down map, metres.")


class TestBoxesScene(BulletScene):
    """A handful of boxes in a square textured room."""

    Params = TestBoxesParams
    __test__ = False  # not a pytest class

    def __init__(self, params: TestBoxesParams, ctx: PluginContext):
        super().__init__(params, ctx)

    def scene_sets(self) -> Mapping[str, Sequence[str]]:
        return {"train": SCENE_IDS[:2], "val": SCENE_IDS[2:3], "test": SCENE_IDS[3:], "all": SCENE_IDS}

    def object_classes(self) -> list[str]:
        return sorted(BOX_CLASSES)

    def make_layout(self, scene_id: str) -> RoomLayout:
        rng = np.random.default_rng(zlib.crc32(scene_id.encode()))
        s = self.params.size_m
        names = sorted(BOX_CLASSES)
        objects: list[Placed] = []
        tries = 0
        while len(objects) < self.params.boxes and tries < 500:
            tries += 1
            w, d, h = rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.7), rng.uniform(0.3, 1.2)
            x, y = rng.uniform(w / 2 + 0.05, s - w / 2 - 0.05), rng.uniform(d / 2 + 0.05, s - d / 2 - 0.05)
            cand = Placed(len(objects), names[len(objects) % len(names)], float(x), float(y), 0.0, 0.0,
                          (float(w), float(d), float(h)), BOX_CLASSES[names[len(objects) % len(names)]], True)
            a = cand.aabb
            near_centre = abs(x - s / 2) < 0.6 + w / 2 and abs(y - s / 2) < 0.6 + d / 2
            if near_centre or any(_overlap(a, o.aabb, 0.6) for o in objects):
                continue  # keep the centre and 0.6 m corridors free, so the room stays connected
            objects.append(cand)
        return RoomLayout(scene_id, "boxes", [(0.0, 0.0, s, s)], rect_outline(s, s), objects,
                          wall_height=2.4, floor_texture="wood_planks_1", wall_texture="brick_wall_1",
                          ceiling_texture="ceiling_tiles_1")


def _overlap(a: Sequence[float], b: Sequence[float], margin: float) -> bool:
    return not (a[2] + margin <= b[0] or b[2] + margin <= a[0] or a[3] + margin <= b[1] or b[3] + margin <= a[1])
