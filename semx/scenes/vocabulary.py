"""The object vocabulary of the built-in rooms: classes, sizes, placement rules, room priors.

Every class says where it goes:

* ``wall``: furniture with its back against a wall (fridge, bed, toilet); blocks movement;
* ``free``: furniture standing in the open (dining table, coffee table); blocks movement;
* ``clutter``: small floor objects dropped in free space (basket, ball); block movement;
* ``on``: small objects resting on a supporting surface of one of the ``on`` classes;
* ``mounted``: hung on a wall at ``mount_z`` metres (painting, mirror, towel); never block;
* ``flat``: lying on the floor, walkable (rug).

Sizes are ``(width along the wall, depth from the wall, height)`` in metres; each instance
scales them by up to ±``jitter``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

ROOM_TYPES = ("kitchen", "living_room", "bedroom", "bathroom")


@dataclass(frozen=True)
class ObjectClass:
    name: str
    size: tuple[float, float, float]
    placement: str  # wall | free | clutter | on | mounted | flat
    colors: tuple[tuple[float, float, float], ...] = ((0.7, 0.7, 0.7),)
    on: tuple[str, ...] = ()  # supports, for placement "on"
    jitter: float = 0.1
    mount_z: float = 1.4  # centre height of mounted objects
    near: str = ""  # free furniture that stands next to another class (chair → dining_table)
    surface: bool = False  # small objects can be put on top of it


_WOOD = ((0.55, 0.38, 0.22), (0.42, 0.28, 0.16), (0.72, 0.56, 0.38), (0.35, 0.22, 0.14))
_WHITE = ((0.93, 0.93, 0.92), (0.86, 0.87, 0.88))
_STEEL = ((0.75, 0.76, 0.78), (0.6, 0.62, 0.64), (0.93, 0.93, 0.92))
_FABRIC = ((0.32, 0.38, 0.55), (0.55, 0.25, 0.22), (0.45, 0.5, 0.35), (0.6, 0.58, 0.52), (0.3, 0.3, 0.32))
_BRIGHT = ((0.85, 0.2, 0.2), (0.2, 0.55, 0.85), (0.95, 0.75, 0.15), (0.3, 0.7, 0.35), (0.8, 0.45, 0.7))
_DARK = ((0.08, 0.08, 0.09), (0.15, 0.15, 0.17))

_C = ObjectClass
CLASSES: dict[str, ObjectClass] = {c.name: c for c in [
    # kitchen
    _C("fridge", (0.75, 0.7, 1.8), "wall", _STEEL, jitter=0.06),
    _C("stove", (0.7, 0.62, 0.9), "wall", _STEEL + _WHITE, jitter=0.05, surface=True),
    _C("counter", (1.3, 0.6, 0.9), "wall", _WOOD + _WHITE, jitter=0.3, surface=True),
    _C("sink", (0.9, 0.6, 0.9), "wall", _WHITE + _WOOD, jitter=0.1, surface=True),
    _C("cabinet", (0.8, 0.45, 1.0), "wall", _WOOD + _WHITE, jitter=0.15, surface=True),
    _C("dining_table", (1.4, 0.9, 0.75), "free", _WOOD, jitter=0.15, surface=True),
    _C("chair", (0.45, 0.45, 0.9), "free", _WOOD + _FABRIC, near="dining_table", jitter=0.05),
    _C("microwave", (0.5, 0.36, 0.3), "on", _STEEL + _DARK, on=("counter", "cabinet"), jitter=0.05),
    _C("toaster", (0.3, 0.18, 0.2), "on", _STEEL + _BRIGHT, on=("counter",), jitter=0.05),
    _C("kettle", (0.2, 0.2, 0.25), "on", _STEEL + _DARK, on=("counter", "stove"), jitter=0.05),
    _C("coffee_machine", (0.25, 0.3, 0.36), "on", _DARK + _STEEL, on=("counter",), jitter=0.05),
    _C("pan", (0.28, 0.28, 0.06), "on", _DARK, on=("stove",), jitter=0.1),
    _C("mug", (0.12, 0.09, 0.1), "on", _WHITE + _BRIGHT, on=("counter", "dining_table", "desk", "coffee_table", "nightstand"), jitter=0.1),
    _C("bowl", (0.17, 0.17, 0.07), "on", _WHITE + _BRIGHT, on=("counter", "dining_table"), jitter=0.1),
    _C("plate", (0.25, 0.25, 0.02), "on", _WHITE, on=("dining_table", "counter"), jitter=0.05),
    _C("bottle", (0.07, 0.07, 0.28), "on", ((0.2, 0.45, 0.25), (0.45, 0.25, 0.1), (0.3, 0.5, 0.7)), on=("counter", "dining_table", "vanity"), jitter=0.1),
    _C("apple", (0.08, 0.08, 0.08), "on", ((0.8, 0.1, 0.1), (0.5, 0.75, 0.2)), on=("dining_table", "counter", "coffee_table"), jitter=0.1),
    _C("tray", (0.42, 0.32, 0.05), "on", _STEEL + _WOOD, on=("dining_table", "counter", "coffee_table"), jitter=0.05),
    _C("trash_can", (0.32, 0.32, 0.5), "clutter", _STEEL + _DARK, jitter=0.1),
    # living room
    _C("sofa", (2.0, 0.9, 0.85), "wall", _FABRIC, jitter=0.12),
    _C("armchair", (0.85, 0.85, 0.85), "wall", _FABRIC, jitter=0.08),
    _C("coffee_table", (1.1, 0.6, 0.42), "free", _WOOD + _DARK, near="sofa", jitter=0.12, surface=True),
    _C("tv_stand", (1.4, 0.45, 0.5), "wall", _WOOD + _DARK, jitter=0.12, surface=True),
    _C("tv", (1.1, 0.08, 0.65), "on", _DARK, on=("tv_stand", "dresser"), jitter=0.12),
    _C("bookshelf", (0.9, 0.35, 1.8), "wall", _WOOD + _WHITE, jitter=0.12),
    _C("book", (0.16, 0.23, 0.04), "on", _BRIGHT + _FABRIC, on=("coffee_table", "nightstand", "desk", "side_table", "dining_table"), jitter=0.15),
    _C("floor_lamp", (0.36, 0.36, 1.6), "clutter", _DARK + _STEEL, jitter=0.08),
    _C("side_table", (0.5, 0.5, 0.55), "wall", _WOOD + _WHITE, jitter=0.1, surface=True),
    _C("table_lamp", (0.26, 0.26, 0.45), "on", _WHITE + _BRIGHT, on=("side_table", "nightstand", "desk", "dresser"), jitter=0.1),
    _C("rug", (2.0, 1.4, 0.012), "flat", _FABRIC + _BRIGHT, jitter=0.2),
    _C("vase", (0.15, 0.15, 0.3), "on", _BRIGHT + _WHITE, on=("side_table", "coffee_table", "dining_table", "dresser", "shelf"), jitter=0.15),
    _C("remote", (0.05, 0.18, 0.02), "on", _DARK, on=("coffee_table", "sofa"), jitter=0.05),
    _C("cushion", (0.42, 0.16, 0.42), "on", _BRIGHT + _FABRIC, on=("sofa", "armchair", "bed"), jitter=0.1),
    _C("teddy_bear", (0.3, 0.25, 0.35), "on", ((0.6, 0.42, 0.25),), on=("bed", "sofa", "armchair"), jitter=0.15),
    _C("ball", (0.22, 0.22, 0.22), "clutter", _WHITE, jitter=0.1),
    _C("plant", (0.5, 0.5, 1.1), "clutter", ((0.2, 0.5, 0.2),), jitter=0.2),
    _C("painting", (0.7, 0.03, 0.55), "mounted", _WOOD, mount_z=1.55, jitter=0.25),
    # bedroom
    _C("bed", (1.6, 2.05, 1.0), "wall", _FABRIC + _WHITE, jitter=0.1, surface=True),
    _C("pillow", (0.6, 0.38, 0.14), "on", _WHITE + _FABRIC, on=("bed",), jitter=0.08),
    _C("nightstand", (0.45, 0.4, 0.55), "wall", _WOOD + _WHITE, jitter=0.08, surface=True),
    _C("wardrobe", (1.2, 0.6, 2.0), "wall", _WOOD + _WHITE, jitter=0.12),
    _C("dresser", (1.2, 0.5, 0.85), "wall", _WOOD + _WHITE, jitter=0.12, surface=True),
    _C("desk", (1.2, 0.6, 0.75), "wall", _WOOD + _WHITE, jitter=0.1, surface=True),
    _C("office_chair", (0.6, 0.6, 1.0), "free", _DARK, near="desk", jitter=0.05),
    _C("laptop", (0.34, 0.24, 0.22), "on", _STEEL + _DARK, on=("desk", "coffee_table", "dining_table"), jitter=0.05),
    _C("alarm_clock", (0.13, 0.07, 0.09), "on", _BRIGHT + _DARK, on=("nightstand", "dresser", "desk"), jitter=0.1),
    _C("basket", (0.42, 0.32, 0.3), "clutter", ((0.7, 0.55, 0.3), (0.55, 0.4, 0.25)), jitter=0.12),
    # bathroom
    _C("toilet", (0.42, 0.68, 0.8), "wall", _WHITE, jitter=0.05),
    _C("bathtub", (1.6, 0.75, 0.56), "wall", _WHITE, jitter=0.08, surface=True),
    _C("vanity", (0.9, 0.5, 0.85), "wall", _WOOD + _WHITE, jitter=0.15, surface=True),
    _C("mirror", (0.7, 0.03, 0.8), "mounted", ((0.75, 0.82, 0.88),), mount_z=1.55, jitter=0.15),
    _C("towel", (0.5, 0.05, 0.75), "mounted", _BRIGHT + _WHITE, mount_z=1.25, jitter=0.1),
    _C("toilet_paper", (0.12, 0.12, 0.11), "on", _WHITE, on=("vanity", "shelf", "cabinet"), jitter=0.05),
    _C("soap_bottle", (0.08, 0.06, 0.18), "on", _BRIGHT, on=("vanity", "bathtub", "sink"), jitter=0.1),
    _C("rubber_duck", (0.1, 0.1, 0.1), "on", ((0.95, 0.8, 0.1),), on=("bathtub", "vanity", "shelf"), jitter=0.1),
    _C("laundry_basket", (0.5, 0.38, 0.55), "clutter", _WHITE + ((0.7, 0.55, 0.3),), jitter=0.1),
    _C("shelf", (0.8, 0.3, 1.4), "wall", _WOOD + _WHITE, jitter=0.15, surface=True),
    _C("barrel", (0.45, 0.45, 0.7), "clutter", ((0.55, 0.35, 0.2),), jitter=0.1),
    _C("towel_stack", (0.3, 0.25, 0.15), "on", _BRIGHT + _WHITE, on=("shelf", "vanity", "bathtub"), jitter=0.1),
]}

#: surfaces that small objects can stand on, and at what fraction of the support's height
SUPPORT_TOP = {"bed": 0.55, "sofa": 0.5, "armchair": 0.5, "bathtub": 1.0, "shelf": 0.55}


@dataclass(frozen=True)
class Prior:
    """How often a class appears in a room type: ``p`` per room, count in ``[lo, hi]``."""

    name: str
    p: float
    lo: int = 1
    hi: int = 1


@dataclass(frozen=True)
class RoomPrior:
    size_x: tuple[float, float]
    size_y: tuple[float, float]
    floors: tuple[str, ...]
    walls: tuple[str, ...]
    furniture: tuple[Prior, ...]
    small: tuple[Prior, ...] = field(default=())


P = Prior
ROOM_PRIORS: dict[str, RoomPrior] = {
    "kitchen": RoomPrior(
        (3.8, 6.0), (3.2, 5.0), ("floor_tiles_bw_1", "marble_2", "concrete_tiles_1", "wood_planks_1"),
        ("drywall_1", "stucco_1", "brick_wall_1", "floor_tiles_white"),
        (P("fridge", 1), P("stove", 1), P("sink", 1), P("counter", 1, 1, 3), P("dining_table", 0.8),
         P("chair", 0.8, 2, 4), P("cabinet", 0.5), P("trash_can", 0.8), P("plant", 0.4),
         P("painting", 0.5), P("shelf", 0.3), P("barrel", 0.2)),
        (P("microwave", 0.9), P("toaster", 0.6), P("kettle", 0.7), P("coffee_machine", 0.5),
         P("pan", 0.8), P("mug", 1, 1, 3), P("bowl", 0.8, 1, 2), P("plate", 0.7, 1, 3),
         P("bottle", 0.8, 1, 2), P("apple", 0.6, 1, 3), P("tray", 0.5), P("vase", 0.3), P("book", 0.3)),
    ),
    "living_room": RoomPrior(
        (4.5, 7.0), (4.0, 6.0), ("wood_1", "wood_2", "wood_planks_1", "concrete_1"),
        ("drywall_1", "stucco_1", "brick_wall_1", "cinder_blocks_1"),
        (P("sofa", 1), P("coffee_table", 0.9), P("tv_stand", 0.9), P("armchair", 0.7, 1, 2),
         P("bookshelf", 0.7, 1, 2), P("floor_lamp", 0.7), P("side_table", 0.7, 1, 2), P("plant", 0.8, 1, 2),
         P("painting", 0.9, 1, 3), P("rug", 0.7), P("ball", 0.3), P("basket", 0.3), P("barrel", 0.2)),
        (P("tv", 1), P("book", 0.9, 2, 5), P("vase", 0.7, 1, 2), P("remote", 0.7), P("cushion", 0.9, 1, 3),
         P("teddy_bear", 0.3), P("table_lamp", 0.7), P("mug", 0.5), P("apple", 0.3), P("laptop", 0.3),
         P("tray", 0.3)),
    ),
    "bedroom": RoomPrior(
        (3.6, 5.5), (3.5, 5.0), ("wood_1", "wood_2", "wood_planks_1", "concrete_tiles_1"),
        ("drywall_1", "stucco_1", "brick_wall_1"),
        (P("bed", 1), P("nightstand", 1, 1, 2), P("wardrobe", 0.9), P("dresser", 0.6), P("desk", 0.5),
         P("office_chair", 0.5), P("painting", 0.8, 1, 2), P("plant", 0.5), P("basket", 0.5),
         P("rug", 0.5), P("bookshelf", 0.4), P("floor_lamp", 0.3), P("ball", 0.2), P("mirror", 0.4)),
        (P("pillow", 1, 1, 2), P("table_lamp", 0.9, 1, 2), P("alarm_clock", 0.8), P("book", 0.8, 1, 4),
         P("teddy_bear", 0.5), P("laptop", 0.5), P("mug", 0.5), P("cushion", 0.4), P("vase", 0.3),
         P("tv", 0.3)),
    ),
    "bathroom": RoomPrior(
        (2.8, 4.0), (2.5, 3.6), ("floor_tiles_white", "floor_tiles_bw_1", "marble_1", "concrete_tiles_1"),
        ("floor_tiles_white", "marble_2", "drywall_1", "stucco_1"),
        (P("toilet", 1), P("bathtub", 0.85), P("vanity", 1), P("mirror", 1), P("towel", 0.9, 1, 2),
         P("laundry_basket", 0.6), P("trash_can", 0.7), P("shelf", 0.6), P("plant", 0.4), P("painting", 0.3),
         P("cabinet", 0.3)),
        (P("soap_bottle", 1, 1, 2), P("toilet_paper", 0.9, 1, 2), P("rubber_duck", 0.6), P("towel_stack", 0.7, 1, 2),
         P("bottle", 0.6, 1, 2), P("vase", 0.3), P("mug", 0.3)),
    ),
}


def object_classes() -> list[str]:
    """Every class a built-in room can contain, sorted."""
    return sorted(CLASSES)
