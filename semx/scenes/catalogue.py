"""The built-in catalogue: 120 room ids in four types, and the train/val/test/all sets.

Like AI2-THOR's FloorPlans, each type has 30 rooms; ids 01–20 train, 21–22 validate and
23–30 test (8 per type, 32 in all).
"""

from __future__ import annotations

from typing import Iterable

from semx.scenes.vocabulary import ROOM_TYPES

PER_TYPE = 30
TRAIN = range(1, 21)
VAL = range(21, 23)
TEST = range(23, 31)


def _ids(numbers: Iterable[int]) -> list[str]:
    return [f"{kind}-{i:02d}" for kind in ROOM_TYPES for i in numbers]


SCENE_SETS: dict[str, list[str]] = {
    "train": _ids(TRAIN),
    "val": _ids(VAL),
    "test": _ids(TEST),
    "all": _ids(range(1, PER_TYPE + 1)),
    **{kind: [f"{kind}-{i:02d}" for i in range(1, PER_TYPE + 1)] for kind in ROOM_TYPES},
}
