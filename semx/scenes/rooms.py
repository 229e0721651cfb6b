"""``rooms``: the built-in indoor scenes (kitchens, living rooms, bedrooms, bathrooms) in pybullet.

See :mod:`semx.scenes.catalogue` for the ids and sets, :mod:`semx.scenes.generator` for how a
room is drawn from its id, and :mod:`semx.scenes.vocabulary` for the object classes.
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace
from typing import Literal, Mapping, Sequence

import numpy as np
from pydantic import Field

from semx.config.base import PluginParams
from semx.protocols import PluginContext
from semx.scenes import assets
from semx.scenes.base import BulletScene
from semx.scenes.catalogue import SCENE_SETS
from semx.scenes.generator import generate
from semx.scenes.layout import Placed, RoomLayout
from semx.scenes.vocabulary import CLASSES, ROOM_PRIORS, object_classes


class RoomsParams(PluginParams):
    renderer: Literal["auto", "tiny", "egl"] | None = Field(
        None, description="Renderer; null takes `env.renderer` from the host (else auto)."
    )
    agent_radius_m: float = Field(0.2, gt=0.05, le=0.5, description="Agent body radius, metres.")
    top_down_cell_m: float = Field(
        0.25, gt=0.0, le=2.0, description="Cell size of the top-down map (coverage denominator), metres."
    )
    layout_cache: int = Field(
        128, ge=0, le=1024, description="Generated room layouts kept in memory (scene switches skip regeneration)."
    )


@functools.lru_cache(maxsize=128)
def _cached_layout(scene_id: str) -> RoomLayout:
    return generate(scene_id)


class RoomsScene(BulletScene):
    """120 generated rooms with textured walls, furniture, small objects and clutter."""

    Params = RoomsParams

    def __init__(self, params: RoomsParams, ctx: PluginContext):
        super().__init__(params, ctx)
        self.texture_source = assets.texture_source()
        self._paintings = assets.portrait_paths()

    def scene_sets(self) -> Mapping[str, Sequence[str]]:
        return SCENE_SETS

    def object_classes(self) -> list[str]:
        return object_classes()

    def paintings(self) -> list[str]:
        return self._paintings

    def make_layout(self, scene_id: str) -> RoomLayout:
        return _cached_layout(scene_id) if self.params.layout_cache else generate(scene_id)

    # domain randomisation ------------------------------------------------------------------

    def randomize(self, layout: RoomLayout, rng: np.random.Generator) -> RoomLayout:
        """One episode's appearance and small layout changes, applied to the built world."""
        dr = self.dr
        world = self.world
        if dr.get("lights"):
            az = rng.uniform(-math.pi, math.pi)
            world.set_light((math.cos(az), math.sin(az), float(rng.uniform(0.8, 2.5))))
        if dr.get("textures"):
            prior = ROOM_PRIORS[layout.room_type]
            world.set_texture("floor", str(rng.choice(prior.floors)))
            world.set_texture("walls", str(rng.choice(prior.walls)))
            for o in layout.objects:
                world.set_color(o, tuple(rng.uniform(0.75, 1.25, 3)))
        objects = list(layout.objects)
        jitter = float(dr.get("furniture_jitter_m") or 0.0)
        moved = False
        if jitter > 0:
            objects, moved = _jitter_furniture(layout, objects, rng, jitter, self.radius)
        if dr.get("small_objects"):
            objects = _replace_small(objects, rng)
            moved = True
        if not moved:
            return layout
        assert self.layout is not None, "randomize() runs on a built world"
        for new, old in zip(objects, self.layout.objects):
            if (new.x, new.y, new.z, new.yaw) != (old.x, old.y, old.z, old.yaw):
                world.move_object(new)
        return layout.with_objects(objects)


def _jitter_furniture(layout: RoomLayout, objects: list[Placed], rng: np.random.Generator, jitter: float,
                      radius: float) -> tuple[list[Placed], bool]:
    """Shift blocking furniture (and what stands on it) by up to ``jitter`` metres, keeping the
    room connected; a shift that breaks a rule is dropped."""
    from semx.scenes import generator as g

    out = list(objects)
    moved = False
    b = g._Builder(layout.with_objects([]), rng)
    for i, o in enumerate(objects):
        if not o.blocks:
            continue
        dx, dy = rng.uniform(-jitter, jitter, 2)
        cand = replace(o, x=o.x + float(dx), y=o.y + float(dy))
        others = [q for j, q in enumerate(out) if j != i and q.blocks]
        b.objects = others
        if not (b.fits_floor(cand.aabb) and b.clear_of(cand.aabb, 0.02) and b.connected(cand)):
            continue
        out[i] = cand
        for j, q in enumerate(out):
            if q.support == o.instance_id:
                out[j] = replace(q, x=q.x + float(dx), y=q.y + float(dy))
        moved = True
    return out, moved


def _replace_small(objects: list[Placed], rng: np.random.Generator) -> list[Placed]:
    """Re-draw where each small object stands on its support (same support, same class)."""
    out = list(objects)
    by_id = {o.instance_id: o for o in objects}
    for i, o in enumerate(objects):
        if o.support < 0 or CLASSES[o.label].placement != "on" or o.label in ("tv", "pillow"):
            continue
        s = by_id[o.support]
        sw, sd = s.size[0], s.size[1]
        w, d = o.size[0], o.size[1]
        if sw <= w + 0.08 or sd <= d + 0.08:
            continue
        u = rng.uniform(-sw / 2 + w / 2 + 0.04, sw / 2 - w / 2 - 0.04)
        v = rng.uniform(-sd / 2 + d / 2 + 0.04, sd / 2 - d / 2 - 0.04)
        c, sn = math.cos(s.yaw), math.sin(s.yaw)
        out[i] = replace(o, x=s.x + c * u - sn * v, y=s.y + sn * u + c * v, yaw=s.yaw + float(rng.uniform(-0.6, 0.6)))
    return out
