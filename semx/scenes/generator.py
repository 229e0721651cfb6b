"""Draw a room from its scene id: footprint, textures, furniture, small objects, clutter.

``generate("kitchen-07")`` always returns the same room on any machine: its random stream is
seeded by a SHA-256 of the id (never Python's salted ``hash()``) and only NumPy's PCG64, whose
output is fixed across platforms, draws from it.

Placement rules, in order:

1. footprint: a rectangle, or (40 %) an L with one corner cut away, sized by the room type;
2. ``wall`` furniture, largest first, backs against a wall segment, never overlapping;
3. ``free`` furniture next to what it belongs to (chairs around the table, the coffee table in
   front of the sofa, the office chair at the desk) or in the open;
4. ``clutter`` in free floor; ``flat`` rugs on open floor; ``mounted`` things on bare wall
   (the mirror over the vanity when there is one);
5. small objects on a surface of one of the classes they belong on.

A blocking piece is kept only if the free space for the agent's body (radius 0.2 m) stays one
connected region covering at least 30 % of the floor, so every room is fully explorable.
"""

from __future__ import annotations

import hashlib
import math
from typing import Callable, Sequence

import numpy as np

from semx.scenes.layout import GRID_RES, Placed, RoomLayout
from semx.scenes.vocabulary import CLASSES, ROOM_PRIORS, ROOM_TYPES, SUPPORT_TOP, Prior

AGENT_RADIUS = 0.2
MIN_FREE_FRACTION = 0.3
CEILING_TEXTURES = ("ceiling_tiles_1", "ceiling_tile_noborder_1", "white_1")

#: an axis-aligned box on the floor, ``(x0, y0, x1, y1)``
Rect = tuple[float, float, float, float]


def scene_rng(scene_id: str, *salt: str) -> np.random.Generator:
    digest = hashlib.sha256("/".join((scene_id, *salt)).encode()).digest()
    return np.random.Generator(np.random.PCG64(int.from_bytes(digest[:16], "little")))


def room_type_of(scene_id: str) -> str:
    kind = scene_id.rsplit("-", 1)[0]
    if kind not in ROOM_TYPES:
        raise ValueError(f"not a room id: {scene_id!r}")
    return kind


def footprint(rng: np.random.Generator, sx: float, sy: float) -> tuple[list[Rect], list[tuple[float, float]]]:
    """``(rects, outline)``: a rectangle or an L-shape (disjoint rects, CCW outline)."""
    if rng.random() >= 0.4:
        return [(0.0, 0.0, sx, sy)], [(0.0, 0.0), (sx, 0.0), (sx, sy), (0.0, sy)]
    cx = round(float(rng.uniform(0.35, 0.5)) * sx, 2)
    cy = round(float(rng.uniform(0.35, 0.5)) * sy, 2)
    corner = int(rng.integers(4))  # which corner is cut: 0 (+x,+y), 1 (-x,+y), 2 (-x,-y), 3 (+x,-y)
    if corner == 0:
        rects = [(0.0, 0.0, sx, sy - cy), (0.0, sy - cy, sx - cx, sy)]
        outline = [(0, 0), (sx, 0), (sx, sy - cy), (sx - cx, sy - cy), (sx - cx, sy), (0, sy)]
    elif corner == 1:
        rects = [(0.0, 0.0, sx, sy - cy), (cx, sy - cy, sx, sy)]
        outline = [(0, 0), (sx, 0), (sx, sy), (cx, sy), (cx, sy - cy), (0, sy - cy)]
    elif corner == 2:
        rects = [(0.0, cy, sx, sy), (cx, 0.0, sx, cy)]
        outline = [(cx, 0), (sx, 0), (sx, sy), (0, sy), (0, cy), (cx, cy)]
    else:
        rects = [(0.0, cy, sx, sy), (0.0, 0.0, sx - cx, cy)]
        outline = [(0, 0), (sx - cx, 0), (sx - cx, cy), (sx, cy), (sx, sy), (0, sy)]
    return rects, [(float(x), float(y)) for x, y in outline]


class _Builder:
    def __init__(self, layout: RoomLayout, rng: np.random.Generator):
        self.layout = layout
        self.rng = rng
        self.objects: list[Placed] = []
        self.floor = layout.floor_mask(GRID_RES)
        self.floor_cells = int(self.floor.sum())

    # checks ------------------------------------------------------------------------------

    def fits_floor(self, aabb: Rect) -> bool:
        x0, y0, x1, y1 = aabb
        if x0 < 0 or y0 < 0:
            return False
        r0, r1 = int(math.floor(y0 / GRID_RES)), int(math.ceil(y1 / GRID_RES))
        c0, c1 = int(math.floor(x0 / GRID_RES)), int(math.ceil(x1 / GRID_RES))
        if r1 > self.floor.shape[0] or c1 > self.floor.shape[1]:
            return False
        return bool(self.floor[r0:r1, c0:c1].all()) and all(
            self.layout.inside(x, y) for x in (x0, x1) for y in (y0, y1))

    def clear_of(self, aabb: Rect, margin: float, which: Callable[[Placed], bool] = lambda o: o.blocks) -> bool:
        return not any(_overlap(aabb, o.aabb, margin) for o in self.objects if which(o))

    def connected(self, extra: Placed) -> bool:
        from semx.scenes.base import largest_component

        lay = self.layout.with_objects(self.objects + [extra])
        free = lay.free_mask(GRID_RES, AGENT_RADIUS + 0.03)
        total = int(free.sum())
        if total < MIN_FREE_FRACTION * self.floor_cells:
            return False
        return int(largest_component(free).sum()) >= total - 2  # allow a stray cell or two

    def add(self, o: Placed) -> bool:
        if o.blocks and not self.connected(o):
            return False
        self.objects.append(o)
        return True

    def make(self, label: str, x: float, y: float, yaw: float, size: Sequence[float], z: float = 0.0,
             support: int = -1, variant: int = 0) -> Placed:
        cls = CLASSES[label]
        color = cls.colors[int(self.rng.integers(len(cls.colors)))]
        blocks = cls.placement in ("wall", "free", "clutter")
        sx, sy, sz = size
        r, g, b = color
        return Placed(len(self.objects), label, float(x), float(y), float(z), float(yaw),
                      (float(sx), float(sy), float(sz)), (float(r), float(g), float(b)), blocks, support, variant)

    def size_of(self, label: str) -> tuple[float, float, float]:
        cls = CLASSES[label]
        j = cls.jitter
        w, d, h = cls.size
        s = self.rng.uniform(1 - j, 1 + j, 3)
        if label in ("counter", "bookshelf", "rug", "sofa"):
            return w * s[0], d * (1 + (s[1] - 1) * 0.3), h * (1 + (s[2] - 1) * 0.3)
        return w * s[0], d * s[1], h * s[2]

    # placement ---------------------------------------------------------------------------

    def against_wall(self, label: str, tries: int = 40, corner: bool = False) -> Placed | None:
        walls = self.layout.walls()
        lengths = np.array([math.hypot(b[0] - a[0], b[1] - a[1]) for a, b, _ in walls])
        for _ in range(tries):
            w, d, h = self.size_of(label)
            i = int(self.rng.choice(len(walls), p=lengths / lengths.sum()))
            (ax, ay), (bx, by), (nx, ny) = walls[i]
            length = lengths[i]
            if length < w + 0.05:
                continue
            if corner and self.rng.random() < 0.75:
                t = (w / 2 + 0.02) if self.rng.random() < 0.5 else (length - w / 2 - 0.02)
            else:
                t = float(self.rng.uniform(w / 2 + 0.02, length - w / 2 - 0.02))
            ux, uy = (bx - ax) / length, (by - ay) / length
            cx = ax + ux * t + nx * (d / 2 + 0.01)
            cy = ay + uy * t + ny * (d / 2 + 0.01)
            yaw = math.atan2(ny, nx) - math.pi / 2
            o = self.make(label, cx, cy, _snap(yaw), (w, d, h))
            if self.fits_floor(o.aabb) and self.clear_of(o.aabb, 0.04) and self.add(o):
                return o
        return None

    def next_to(self, label: str, anchor: Placed) -> list[Placed]:
        """Chairs around a table, a coffee table before a sofa, an office chair at a desk."""
        out = []
        ax, ay = anchor.x, anchor.y
        fwd = (-math.sin(anchor.yaw), math.cos(anchor.yaw))
        side = (math.cos(anchor.yaw), math.sin(anchor.yaw))
        w, d, h = self.size_of(label)
        if label == "chair":
            aw, ad = anchor.size[0], anchor.size[1]
            spots = [(side, aw / 2 + 0.05 + d / 2, math.pi / 2), ((-side[0], -side[1]), aw / 2 + 0.05 + d / 2, -math.pi / 2),
                     (fwd, ad / 2 + 0.05 + d / 2, math.pi), ((-fwd[0], -fwd[1]), ad / 2 + 0.05 + d / 2, 0.0)]
            order = self.rng.permutation(len(spots))
            for k in order:
                (vx, vy), dist, turn = spots[k]
                o = self.make(label, ax + vx * dist, ay + vy * dist, _snap(anchor.yaw + turn + math.pi), (w, d, h))
                if self.fits_floor(o.aabb) and self.clear_of(o.aabb, 0.02) and self.add(o):
                    out.append(o)
            return out
        gap = 0.45 if label == "coffee_table" else 0.1
        dist = anchor.size[1] / 2 + gap + d / 2
        if label == "office_chair":
            dist = anchor.size[1] / 2 - 0.05 + d / 2
        o = self.make(label, ax + fwd[0] * dist, ay + fwd[1] * dist, _snap(anchor.yaw + (math.pi if label == "office_chair" else 0)), (w, d, h))
        if self.fits_floor(o.aabb) and self.clear_of(o.aabb, 0.03) and self.add(o):
            out.append(o)
        return out

    def in_open(self, label: str, tries: int = 40) -> Placed | None:
        ex, ey = self.layout.extent
        for _ in range(tries):
            w, d, h = self.size_of(label)
            yaw = float(self.rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 2]))
            o = self.make(label, self.rng.uniform(0, ex), self.rng.uniform(0, ey), yaw, (w, d, h))
            margin = 0.1 if CLASSES[label].placement == "clutter" else 0.5
            if not self.fits_floor(o.aabb):
                continue
            if CLASSES[label].placement == "flat":
                if self.clear_of(o.aabb, 0.05, lambda q: q.label == "rug") and self.add(o):
                    return o
                continue
            if self.clear_of(o.aabb, margin) and self.add(o):
                return o
        return None

    def mounted(self, label: str, over: Placed | None = None, tries: int = 30) -> Placed | None:
        walls = self.layout.walls()
        cls = CLASSES[label]
        for k in range(tries):
            w, d, h = self.size_of(label)
            if over is not None and k < 3:
                nx, ny = -math.sin(over.yaw), math.cos(over.yaw)
                bx, by = over.x - nx * (over.size[1] / 2 + 0.01), over.y - ny * (over.size[1] / 2 + 0.01)
                z = over.top + 0.15
            else:
                i = int(self.rng.integers(len(walls)))
                (ax, ay), (ex, ey), (nx, ny) = walls[i]
                length = math.hypot(ex - ax, ey - ay)
                if length < w + 0.3:
                    continue
                t = self.rng.uniform(w / 2 + 0.1, length - w / 2 - 0.1)
                bx, by = ax + (ex - ax) / length * t, ay + (ey - ay) / length * t
                z = cls.mount_z - h / 2
            o = self.make(label, bx + nx * d / 2, by + ny * d / 2, _snap(math.atan2(ny, nx) - math.pi / 2), (w, d, h), z=z,
                          variant=int(self.rng.integers(1 << 16)))
            strip = _grow(o.aabb, nx, ny, 0.5)
            tall = lambda q: q.blocks and q.top > z - 0.05 and q is not over  # noqa: E731, B023 - used in this iteration only
            if self.clear_of(strip, 0.02, tall) and self.clear_of(o.aabb, 0.1, lambda q: CLASSES[q.label].placement == "mounted"):
                self.objects.append(o)
                return o
        return None

    def on_support(self, label: str) -> Placed | None:
        cls = CLASSES[label]
        supports = [o for o in self.objects if o.label in cls.on]
        if not supports:
            return None
        for _ in range(12):
            s = supports[int(self.rng.integers(len(supports)))]
            w, d, h = self.size_of(label)
            sw, sd = s.size[0], s.size[1]
            m = 0.04
            top = s.z + s.size[2] * SUPPORT_TOP.get(s.label, 1.0)
            if label == "tv":  # against the back of the stand
                u, v = 0.0, -sd / 2 + max(d, 0.2) / 2 + 0.02
            elif label == "pillow":
                u, v = self.rng.uniform(-sw / 2 + w / 2 + m, sw / 2 - w / 2 - m), -sd / 2 + 0.12 + d / 2
            elif label in ("cushion", "teddy_bear") and s.label in ("sofa", "armchair"):
                u, v = self.rng.uniform(-sw / 2 + 0.2 + w / 2, sw / 2 - 0.2 - w / 2) if sw > w + 0.45 else 0.0, -sd / 2 + 0.22 + d / 2
            elif s.label == "bathtub":
                u, v = self.rng.uniform(-sw / 2 + w / 2 + 0.02, sw / 2 - w / 2 - 0.02), sd / 2 - 0.05
                top = s.top
            else:
                if sw < w + 2 * m or sd < d + 2 * m:
                    continue
                u = self.rng.uniform(-sw / 2 + w / 2 + m, sw / 2 - w / 2 - m)
                v = self.rng.uniform(-sd / 2 + d / 2 + m, sd / 2 - d / 2 - m)
            c, sn = math.cos(s.yaw), math.sin(s.yaw)
            x, y = s.x + c * u - sn * v, s.y + sn * u + c * v
            yaw = s.yaw + (float(self.rng.uniform(-0.5, 0.5)) if label not in ("tv", "pillow", "laptop") else 0.0)
            o = self.make(label, x, y, yaw, (w, d, h), z=top, support=s.instance_id)
            same = lambda q, sid=s.instance_id: q.support == sid  # noqa: E731
            if self.clear_of(o.aabb, 0.01, same):
                self.objects.append(o)
                return o
        return None


def generate(scene_id: str) -> RoomLayout:
    """The room of ``scene_id`` (``<room type>-NN``), identical on every machine."""
    kind = room_type_of(scene_id)
    prior = ROOM_PRIORS[kind]
    rng = scene_rng(scene_id)
    sx = round(float(rng.uniform(*prior.size_x)), 2)
    sy = round(float(rng.uniform(*prior.size_y)), 2)
    rects, outline = footprint(rng, sx, sy)
    layout = RoomLayout(
        scene_id, kind, rects, outline, [],
        wall_height=round(float(rng.uniform(2.5, 2.8)), 2),
        floor_texture=str(rng.choice(prior.floors)),
        wall_texture=str(rng.choice(prior.walls)),
        ceiling_texture=str(rng.choice(CEILING_TEXTURES)),
        light_direction=(float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), 2.0),
    )
    b = _Builder(layout, rng)
    drawn: list[tuple[str, int]] = []
    for pr in prior.furniture:
        n = _count(rng, pr)
        if n:
            drawn.append((pr.name, n))
    order = {"wall": 0, "free": 1, "clutter": 2, "flat": 3, "mounted": 4}
    drawn.sort(key=lambda item: (order[CLASSES[item[0]].placement], -np.prod(CLASSES[item[0]].size[:2])))
    for name, n in drawn:
        cls = CLASSES[name]
        for _ in range(n):
            if cls.placement == "wall":
                b.against_wall(name, corner=name in ("bathtub", "wardrobe", "fridge", "bookshelf", "toilet"))
            elif cls.placement == "free":
                anchors = [o for o in b.objects if o.label == cls.near]
                if cls.near and anchors:
                    if name == "chair":
                        got = b.next_to(name, anchors[0])
                        del got
                        break  # chairs go round the table in one go
                    b.next_to(name, anchors[len([o for o in b.objects if o.label == name]) % len(anchors)])
                elif not cls.near or name in ("dining_table",):
                    b.in_open(name)
            elif cls.placement in ("clutter", "flat"):
                b.in_open(name)
            elif cls.placement == "mounted":
                over = next((o for o in b.objects if o.label == "vanity"), None) if name == "mirror" else None
                if over is not None and any(q.label == "mirror" for q in b.objects):
                    over = None
                b.mounted(name, over)
    for pr in prior.small:
        for _ in range(_count(rng, pr)):
            b.on_support(pr.name)
    layout.objects = b.objects
    return layout


def _count(rng: np.random.Generator, pr: Prior) -> int:
    if rng.random() >= pr.p:
        return 0
    return int(rng.integers(pr.lo, pr.hi + 1))


def _snap(yaw: float) -> float:
    """Round a yaw to the nearest multiple of π/2 (furniture footprints stay axis-aligned)."""
    q = round(yaw / (math.pi / 2)) % 4
    return (0.0, math.pi / 2, math.pi, -math.pi / 2)[q]


def _overlap(a: Sequence[float], b: Sequence[float], margin: float) -> bool:
    return not (a[2] + margin <= b[0] or b[2] + margin <= a[0] or a[3] + margin <= b[1] or b[3] + margin <= a[1])


def _grow(aabb: Rect, nx: float, ny: float, depth: float) -> Rect:
    x0, y0, x1, y1 = aabb
    return (min(x0, x0 + nx * depth), min(y0, y0 + ny * depth), max(x1, x1 + nx * depth), max(y1, y1 + ny * depth))
