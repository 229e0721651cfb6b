"""What each object class looks like: a few primitives or a packaged mesh, in its local frame.

The local frame has its origin at the centre of the footprint on the floor, ``x`` along the
object's width, ``+y`` towards its front (away from the wall it stands against), ``z`` up.
Meshes come from pybullet_data (mug, tray, teddy, duck, soccer ball, table texture) and miniworld
(office chair, office desk, barrel, potted tree), when installed; otherwise primitives stand in.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from semx.scenes import assets
from semx.scenes.layout import Placed

RGB = tuple[float, float, float]
DARK: RGB = (0.1, 0.1, 0.11)
WHITE: RGB = (0.92, 0.92, 0.9)
STEEL: RGB = (0.7, 0.71, 0.73)
WOOD: RGB = (0.55, 0.38, 0.22)


@dataclass(frozen=True)
class Part:
    shape: str  # box | cyl | sphere | mesh
    pos: tuple[float, float, float]  # centre in the local frame
    dims: tuple[float, float, float]  # box: full sizes; cyl: (radius, radius, length); sphere: (r, r, r)
    color: RGB
    texture: str | None = None  # texture name (assets.texture_path) or a file path
    mesh: str | None = None  # OBJ path
    mesh_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    mesh_orn: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)


Y_UP_TO_Z_UP = (math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4))  # +90° about x


def box(x: float, y: float, z: float, sx: float, sy: float, sz: float, color: RGB, texture: str | None = None) -> Part:
    return Part("box", (x, y, z), (sx, sy, sz), color, texture)


def cyl(x: float, y: float, z: float, r: float, length: float, color: RGB, texture: str | None = None) -> Part:
    return Part("cyl", (x, y, z), (r, r, length), color, texture)


def sphere(x: float, y: float, z: float, r: float, color: RGB) -> Part:
    return Part("sphere", (x, y, z), (r, r, r), color)


def _mesh(path: str, size: tuple[float, float, float], color: RGB, texture: str | None,
          y_up: bool) -> Part:
    """A mesh scaled to fill ``size`` (w, d, h), standing on z = 0, centred on the footprint."""
    lo, hi = assets.obj_bounds(path)
    ext = hi - lo
    if y_up:  # file axes (x, y, z) → local (x, -z, y) after +90° about x
        sx, sy, sz = size[0] / ext[0], size[2] / ext[1], size[1] / ext[2]
        cx, cy, cz = -(lo[0] + hi[0]) / 2 * sx, (lo[2] + hi[2]) / 2 * sz, -lo[1] * sy
        return Part("mesh", (cx, cy, cz), size, color, texture, path, (sx, sy, sz), Y_UP_TO_Z_UP)
    sx, sy, sz = size[0] / ext[0], size[1] / ext[1], size[2] / ext[2]
    cx, cy, cz = -(lo[0] + hi[0]) / 2 * sx, -(lo[1] + hi[1]) / 2 * sy, -lo[2] * sz
    return Part("mesh", (cx, cy, cz), size, color, texture, path, (sx, sy, sz))


def _scaled(color: RGB, k: float) -> RGB:
    """``color`` with each channel times ``k``."""
    r, g, b = color
    return (r * k, g * k, b * k)


def _lightened(color: RGB, k: float) -> RGB:
    """``color`` with each channel times ``k``, at most 1."""
    r, g, b = color
    return (min(1.0, r * k), min(1.0, g * k), min(1.0, b * k))


def _raised(part: Part, dz: float) -> Part:
    return replace(part, pos=(part.pos[0], part.pos[1], part.pos[2] + dz))


def _pb(name: str) -> str:
    return str(assets.pybullet_data_dir() / name)


def _mw(name: str, size: tuple[float, float, float], color: RGB, fallback: list[Part]) -> list[Part]:
    found = assets.miniworld_mesh(name)
    if found is None:
        return fallback
    obj, png = found
    return [_mesh(obj, size, (1.0, 1.0, 1.0) if png else color, png, y_up=True)]


def _legs(w: float, d: float, h: float, r: float, color: RGB, inset: float = 0.06) -> list[Part]:
    return [cyl(sx * (w / 2 - inset), sy * (d / 2 - inset), h / 2, r, h, color)
            for sx in (-1, 1) for sy in (-1, 1)]


# Builders: one per object class (or family of classes), all with the signature
# (label, width, depth, height, color, painting) -> parts in the local frame.

def _fridge(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [box(0, 0, h / 2, w, d, h, c), box(0, d / 2 + 0.005, h * 0.62, w * 0.96, 0.01, 0.008, DARK),
            box(w * 0.38, d / 2 + 0.02, h * 0.78, 0.03, 0.03, 0.3, DARK),
            box(w * 0.38, d / 2 + 0.02, h * 0.42, 0.03, 0.03, 0.3, DARK)]


def _stove(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    out = [box(0, 0, (h - 0.02) / 2, w, d, h - 0.02, c), box(0, 0, h - 0.01, w, d, 0.02, DARK),
           box(0, d / 2 + 0.005, h * 0.45, w * 0.8, 0.01, h * 0.45, DARK)]
    out += [cyl(sx * w / 4, sy * d / 4, h + 0.002, 0.08, 0.006, (0.3, 0.3, 0.3)) for sx in (-1, 1) for sy in (-1, 1)]
    return out


def _cabinet(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    top = 0.04
    body_color = c
    out = [box(0, 0, (h - top) / 2, w, d, h - top, body_color, "wood_2" if sum(c) < 1.8 else None)]
    top_tex = "marble_1" if n in ("counter", "sink", "vanity") else "wood_1"
    out.append(box(0, 0, h - top / 2, w + 0.02, d + 0.02, top, (1, 1, 1), top_tex))
    doors = 2 if w > 0.6 else 1
    for i in range(doors):
        x = (i + 0.5) * w / doors - w / 2
        out.append(box(x, d / 2 + 0.004, (h - top) / 2, w / doors - 0.04, 0.008, h - top - 0.08,
                       _lightened(body_color, 1.15)))
        out.append(box(x + (0.35 if i else -0.35) * w / doors * (1 if doors > 1 else 0), d / 2 + 0.015,
                       h * 0.7, 0.02, 0.02, 0.12, DARK))
    if n in ("sink", "vanity"):
        out.append(box(0, 0.02, h + 0.003, w * 0.5, d * 0.55, 0.006, STEEL))
        out.append(cyl(0, -d / 2 + 0.08, h + 0.12, 0.015, 0.24, STEEL))
    return out


def _table(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    tex = _pb("table/table.png")
    return [box(0, 0, h - 0.02, w, d, 0.04, (1, 1, 1), tex)] + _legs(w, d, h - 0.04, 0.025, DARK if n == "coffee_table" else c)


def _chair(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [box(0, 0, 0.45, w, d, 0.05, c), box(0, -d / 2 + 0.025, 0.68, w, 0.04, 0.45, c)] + _legs(w, d, 0.43, 0.018, DARK, 0.04)


def _office_chair(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return _mw("office_chair", (w, d, h), c, [cyl(0, 0, 0.23, 0.04, 0.45, DARK), box(0, 0, 0.47, w * 0.8, d * 0.8, 0.08, c),
                                             box(0, -d * 0.35, 0.75, w * 0.75, 0.06, 0.5, c), cyl(0, 0, 0.03, w * 0.4, 0.05, DARK)])


def _sofa(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    arm = 0.16
    return [box(0, 0.05, 0.22, w, d - 0.1, 0.3, c), box(0, 0.08, 0.42, w - 2 * arm, d - 0.26, 0.12, _scaled(c, 1.1)),
            box(0, -d / 2 + 0.1, h / 2 + 0.05, w, 0.2, h - 0.1, c),
            box(-w / 2 + arm / 2, 0.05, 0.33, arm, d - 0.1, 0.5, c), box(w / 2 - arm / 2, 0.05, 0.33, arm, d - 0.1, 0.5, c)]


def _bed(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [box(0, 0, 0.15, w, d, 0.3, WOOD, "wood_2"), box(0, 0.02, 0.42, w - 0.06, d - 0.06, 0.24, WHITE),
            box(0, 0.25, 0.55, w - 0.02, d * 0.68, 0.03, c), box(0, -d / 2 + 0.04, h / 2, w + 0.04, 0.08, h, WOOD, "wood_2")]


def _shelf(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    out = [box(0, 0, h / 2, w, d, h, c, "wood_2" if sum(c) < 1.8 else None)]
    if n == "wardrobe":
        out += [box(0, d / 2 + 0.004, h / 2, 0.01, 0.01, h - 0.1, DARK),
                box(-0.06, d / 2 + 0.02, h * 0.55, 0.02, 0.02, 0.25, DARK), box(0.06, d / 2 + 0.02, h * 0.55, 0.02, 0.02, 0.25, DARK)]
        return out
    levels = 5 if n == "bookshelf" else 4
    for i in range(1, levels):
        z = h * i / levels
        out.append(box(0, d / 2 - 0.005, z + h / levels / 2, w - 0.06, 0.01, h / levels - 0.04, (0.12, 0.1, 0.08)))
        if n == "bookshelf":
            out += _books(w, d, z, i)
    return out


def _books(w: float, d: float, z: float, i: int) -> list[Part]:
    """The books standing on shelf level ``i`` (at height ``z``) of a bookshelf of width ``w``."""
    out: list[Part] = []
    for j in range(int((w - 0.1) / 0.06)):
        if (j * 7 + i * 3) % 5 == 0:
            continue
        col = ((0.7, 0.2, 0.15), (0.2, 0.35, 0.6), (0.85, 0.75, 0.3), (0.25, 0.5, 0.3))[(j + i) % 4]
        out.append(box(-w / 2 + 0.08 + j * 0.06, d / 2 - 0.03, z + 0.12, 0.045, 0.05, 0.22, col))
    return out


def _tv(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [box(0, 0, 0.015, w * 0.35, d * 2, 0.03, DARK), box(0, 0, 0.08, 0.06, 0.04, 0.12, DARK),
            box(0, 0, 0.14 + (h - 0.14) / 2, w, 0.05, h - 0.14, DARK),
            box(0, 0.027, 0.14 + (h - 0.14) / 2, w - 0.04, 0.004, h - 0.18, (0.12, 0.16, 0.22))]


def _toilet(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [box(0, -d / 2 + 0.09, 0.6, w, 0.18, 0.4, c), cyl(0, 0.07, 0.2, w * 0.3, 0.4, c),
            cyl(0, 0.1, 0.41, w * 0.46, 0.04, c), cyl(0, 0.1, 0.432, w * 0.34, 0.006, (0.7, 0.8, 0.85))]


def _bathtub(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [box(0, 0, h / 2, w, d, h, c), box(0, 0, h + 0.002, w - 0.16, d - 0.16, 0.004, (0.65, 0.78, 0.85)),
            cyl(-w / 2 + 0.15, -d / 2 + 0.05, h + 0.1, 0.02, 0.2, STEEL)]


def _floor_lamp(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [cyl(0, 0, 0.02, w * 0.4, 0.04, DARK), cyl(0, 0, h / 2, 0.015, h, c),
            cyl(0, 0, h - 0.15, w / 2, 0.3, (0.95, 0.9, 0.75))]


def _table_lamp(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [cyl(0, 0, 0.02, w * 0.3, 0.04, c), cyl(0, 0, h * 0.35, 0.012, h * 0.6, STEEL),
            cyl(0, 0, h * 0.78, w / 2, h * 0.42, (0.95, 0.9, 0.75))]


def _plant(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    fallback = [cyl(0, 0, 0.15, w * 0.3, 0.3, (0.6, 0.35, 0.2)), sphere(0, 0, 0.3 + (h - 0.3) / 2, min(w, h - 0.3) / 2, c)]
    found = assets.miniworld_mesh("tree")
    if found is None:
        return fallback
    return [cyl(0, 0, 0.14, w * 0.28, 0.28, (0.6, 0.35, 0.2)), _raised(_mesh(found[0], (w, d, h - 0.22), c, None, True), 0.22)]


def _barrel(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return _mw("barrel", (w, d, h), c, [cyl(0, 0, h / 2, w / 2, h, c)])


def _trash_can(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [cyl(0, 0, h / 2, w / 2, h, c), cyl(0, 0, h + 0.01, w / 2 + 0.01, 0.02, DARK)]


def _basket(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [box(0, 0, h / 2, w, d, h, c), box(0, 0, h - 0.005, w - 0.04, d - 0.04, 0.012, (0.3, 0.25, 0.2))]


def _rug(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [box(0, 0, h / 2, w, d, h, c), box(0, 0, h + 0.001, w - 0.2, d - 0.2, 0.002, _scaled(c, 0.7))]


def _framed(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    frame = WOOD if n == "painting" else STEEL
    inner = (1, 1, 1) if painting else (0.75, 0.82, 0.88)
    return [box(0, d / 2, h / 2, w, d, h, frame), box(0, d + 0.002, h / 2, w - 0.08, 0.004, h - 0.08, inner, painting)]


def _towel(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [box(0, 0.04, h, w + 0.1, 0.025, 0.025, STEEL), box(0, 0.04, h / 2, w, 0.03, h, c)]


def _mug(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [_mesh(_pb("objects/mug.obj"), (0.11, 0.09, h), c, None, False)]


def _tray(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [_mesh(_pb("tray/tray_textured.obj"), (w, d, h), c, None, False)]


def _teddy_bear(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [_mesh(_pb("teddy2_VHACD_CHs.obj"), (w, d, h), c, None, False)]


def _rubber_duck(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [_mesh(_pb("duck.obj"), (w, d, h), (1, 1, 1), _pb("duckCM.png"), True)]


def _ball(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [_mesh(_pb("soccerball.obj"), (w, d, h), (1, 1, 1), None, False)]


def _microwave(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [box(0, 0, h / 2, w, d, h, c), box(-w * 0.12, d / 2 + 0.003, h / 2, w * 0.65, 0.006, h * 0.75, DARK),
            box(w * 0.36, d / 2 + 0.003, h / 2, w * 0.15, 0.006, h * 0.7, (0.3, 0.3, 0.3))]


def _laptop(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [box(0, 0, 0.01, w, d, 0.02, c), box(0, -d / 2 + 0.01, 0.02 + (h - 0.02) / 2, w, 0.012, h - 0.02, c),
            box(0, -d / 2 + 0.018, 0.02 + (h - 0.02) / 2, w - 0.03, 0.003, h - 0.05, (0.2, 0.3, 0.5))]


def _vessel(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    out = [cyl(0, 0, h * 0.4, w / 2, h * 0.8, c)]
    if n in ("bottle", "soap_bottle", "vase"):
        out.append(cyl(0, 0, h * 0.9, w / 5, h * 0.2, c if n != "soap_bottle" else WHITE))
    if n == "kettle":
        out.append(box(w / 2, 0, h * 0.55, 0.04, 0.03, h * 0.4, DARK))
    return out


def _dish(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    out = [cyl(0, 0, h / 2, w / 2, h, c)]
    if n == "pan":
        out.append(box(w / 2 + 0.08, 0, h * 0.7, 0.16, 0.03, 0.02, DARK))
    return out


def _apple(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [sphere(0, 0, h / 2, h / 2, c)]


def _coffee_machine(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [box(0, -d * 0.2, h / 2, w, d * 0.6, h, c), box(0, d * 0.2, 0.02, w, d * 0.6, 0.04, c),
            box(0, d * 0.3, h * 0.85, w, d * 0.4, h * 0.3, c), cyl(0, d * 0.25, 0.1, 0.04, 0.1, WHITE)]


def _toaster(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [box(0, 0, h / 2, w, d, h, c), box(-w * 0.2, 0, h + 0.002, w * 0.35, 0.03, 0.004, DARK),
            box(w * 0.2, 0, h + 0.002, w * 0.35, 0.03, 0.004, DARK)]


def _alarm_clock(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    return [box(0, 0, h / 2, w, d, h, c), box(0, d / 2 + 0.002, h / 2, w * 0.7, 0.004, h * 0.6, (0.1, 0.8, 0.3))]


def _plain_box(n: str, w: float, d: float, h: float, c: RGB, painting: str | None) -> list[Part]:
    """Pillows, cushions, books, remotes, towel stacks and any class without a builder of its own."""
    return [box(0, 0, h / 2, w, d, h, c)]


Builder = Callable[[str, float, float, float, RGB, "str | None"], list[Part]]

_BUILDERS: dict[str, Builder] = {
    "fridge": _fridge, "stove": _stove,
    **dict.fromkeys(("counter", "cabinet", "vanity", "sink", "dresser", "nightstand", "tv_stand", "side_table"), _cabinet),
    **dict.fromkeys(("dining_table", "coffee_table", "desk"), _table),
    "chair": _chair, "office_chair": _office_chair, "sofa": _sofa, "armchair": _sofa, "bed": _bed,
    **dict.fromkeys(("wardrobe", "bookshelf", "shelf"), _shelf),
    "tv": _tv, "toilet": _toilet, "bathtub": _bathtub, "floor_lamp": _floor_lamp, "table_lamp": _table_lamp,
    "plant": _plant, "barrel": _barrel, "trash_can": _trash_can, "laundry_basket": _basket, "basket": _basket,
    "rug": _rug, "painting": _framed, "mirror": _framed, "towel": _towel,
    "mug": _mug, "tray": _tray, "teddy_bear": _teddy_bear, "rubber_duck": _rubber_duck, "ball": _ball,
    "microwave": _microwave, "laptop": _laptop,
    **dict.fromkeys(("kettle", "vase", "bottle", "toilet_paper", "soap_bottle"), _vessel),
    **dict.fromkeys(("bowl", "plate", "pan"), _dish),
    "apple": _apple, "pillow": _plain_box, "cushion": _plain_box,
    "coffee_machine": _coffee_machine, "toaster": _toaster, "alarm_clock": _alarm_clock,
}


def parts(o: Placed, painting: str | None = None) -> list[Part]:
    """The parts of object ``o`` in its local frame (book, remote, towel_stack and any unknown class: a box)."""
    w, d, h = o.size
    return _BUILDERS.get(o.label, _plain_box)(o.label, w, d, h, o.color, painting)
