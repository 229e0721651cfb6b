"""The egocentric crop of the agent's own map (``env.observe_grid``): it turns with the agent,
reads the seen and occupied cells under each crop cell, and calls outside the map unknown."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semx.perception.egogrid import EGOGRID_SIZE, EgoGridParams, crop, crop_offsets
from semx.perception.mapping import FREE, OCCUPIED
from semx.protocols import Pose

P = EgoGridParams(cells=4, cell_m=1.0, samples=2, map_cell_m=0.5)


def _maps(n=40):
    """A 20 m map (0.5 m cells) with its origin at (-10, -10): floor seen east of x = 1 m,
    an obstacle band north of y = 1 m."""
    seen = np.zeros((n, n), dtype=bool)
    occ = np.zeros((n, n), dtype=bool)
    xs = -10 + (np.arange(n) + 0.5) * 0.5
    seen[:, xs > 1.0] = True
    occ[xs > 1.0, :] = True  # rows are y
    return seen, occ


def _grid(pose):
    seen, occ = _maps()
    state = np.where(occ, OCCUPIED, FREE).astype(np.uint8)
    return crop(seen, state, (-10.0, -10.0), 0.5, pose, crop_offsets(P))


def test_the_default_crop_is_512_values():
    assert EGOGRID_SIZE == 2 * 16 * 16 == EgoGridParams().size


def test_facing_east_the_seen_floor_is_ahead_and_the_obstacles_to_the_left():
    g = _grid(Pose(0.0, 0.0, 0.0))
    seen, occ = g
    # rows: ahead 1.5, 0.5, -0.5, -1.5 m; floor is seen beyond x = 1 m, so the first row only
    assert seen[0].tolist() == [1.0] * 4 and seen[1:].sum() == 0
    # columns: left 1.5, 0.5, -0.5, -1.5 m; facing east, left is north: obstacles beyond y = 1
    assert occ[:, 0].tolist() == [1.0] * 4 and occ[:, 1:].sum() == 0


def test_the_crop_turns_with_the_agent():
    # facing north, east (the seen floor) is to the right, north (the obstacles) ahead
    seen, occ = _grid(Pose(0.0, 0.0, math.pi / 2))
    assert seen[:, 3].tolist() == [1.0] * 4 and seen[:, :3].sum() == 0
    assert occ[0].tolist() == [1.0] * 4 and occ[1:].sum() == 0
    # facing west, both are behind and to the right
    seen, occ = _grid(Pose(0.0, 0.0, math.pi))
    assert seen[3].tolist() == [1.0] * 4 and seen[:3].sum() == 0
    assert occ[:, 3].tolist() == [1.0] * 4 and occ[:, :3].sum() == 0


def test_a_cell_half_over_the_edge_reads_the_share_of_its_samples():
    # at x = 0.5 the first row (ahead 1.0-2.0 m, x 1.5-2.5) is seen, the second (x 0.5-1.5) half
    seen, _ = _grid(Pose(0.5, 0.0, 0.0))
    assert seen[0].tolist() == [1.0] * 4
    assert seen[1].tolist() == pytest.approx([0.5] * 4)


def test_outside_the_map_is_unknown():
    seen, occ = _grid(Pose(9.5, 9.5, 0.0))  # the map's north-east corner, facing east
    # the first row (ahead, x > 10.5) and column (left, y > 10.5) lie off the map; the second half
    assert seen[0].sum() == 0 and occ[:, 0].sum() == 0
    assert seen[1, 2:].tolist() == pytest.approx([0.5] * 2) and occ[2:, 1].tolist() == pytest.approx([0.5] * 2)
    assert seen[1, 1] == pytest.approx(0.25)  # a quarter of it on the map
    # behind and to the right the map is seen floor with obstacles everywhere
    assert seen[2:, 2:].min() == 1.0 and occ[2:, 2:].min() == 1.0
