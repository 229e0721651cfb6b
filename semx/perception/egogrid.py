"""The agent's own map as a small egocentric image (``env.observe_grid``).

:mod:`semx.perception.egomap` reduces the agent's map to 17 numbers around its heading; the
planners (``frontier``, ``nbv``) plan on the whole map. This module hands a learner the map
itself, the way learned explorers read one (an egocentric crop, as in Active Neural SLAM,
Chaplot et al. 2020), built only from what the agent sensed (its depth frames and odometry pose;
never the scene's ground truth):

* a :class:`~semx.baselines.ownmap.SeenMap` of the episode, the frontier planner's own map:
  passable and occupied cells from depth out to ``max_range_m``, *seen floor* out to the
  coverage metric's radius, and the cell in front marked occupied whenever a move is blocked;
* a square of ``cells × cells`` cells of ``cell_m`` metres centred on the agent and turned with
  it: row 0 is the farthest ahead, column 0 the farthest to the left. Two channels per cell,
  each the share of the map's fine cells under it (``samples × samples`` points per cell):

  - ``seen``: floor the agent has seen (what coverage counts);
  - ``occupied``: obstacles it has seen or bumped into.

  Outside the map both are 0 (unknown).

So the observation grows by ``2 · cells²`` values (512 at the defaults, an 8 m square of 0.5 m
cells), all in ``[0, 1]``, seen channel first, rows in order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from semx.perception.mapping import OCCUPIED, integrate_step
from semx.protocols import CameraIntrinsics, Frame, Pose

if TYPE_CHECKING:
    from semx.baselines.ownmap import SeenMap


@dataclass(frozen=True)
class EgoGridParams:
    cells: int = 16  # side of the crop, in its cells
    cell_m: float = 0.5  # a crop cell, metres: the crop spans cells * cell_m = 8 m
    samples: int = 5  # points per crop cell side, averaged over the map's fine cells
    map_cell_m: float = 0.1  # the map's own cell (the frontier planner's)
    extent_m: float = 32.0  # side of the square map, centred on the start pose
    max_range_m: float = 4.0  # depth used for passable and occupied cells
    body_m: float = 0.2  # robot radius: a blocked move marks the cell this far + half a step ahead

    @property
    def size(self) -> int:
        return 2 * self.cells * self.cells


#: values appended to the observation by ``env.observe_grid`` (the default crop)
EGOGRID_SIZE = EgoGridParams().size


class _MapParams:
    """What :class:`~semx.perception.mapping.OccupancyMap` reads of its params."""

    def __init__(self, p: EgoGridParams):
        self.cell_m, self.extent_m, self.max_range_m = p.map_cell_m, p.extent_m, p.max_range_m


def crop_offsets(p: EgoGridParams) -> np.ndarray:
    """The sample points of the crop in the agent's frame, ``(cells, cells, samples², 2)`` of
    (ahead, left) metres: row 0 farthest ahead, column 0 farthest left."""
    half = p.cells * p.cell_m / 2
    centres = half - (np.arange(p.cells) + 0.5) * p.cell_m  # row i: ahead; col j: left
    sub = (np.arange(p.samples) + 0.5) / p.samples * p.cell_m - p.cell_m / 2
    du, dv = np.meshgrid(sub, sub, indexing="ij")
    ahead = centres[:, None, None] + du.reshape(-1)[None, None, :]
    left = centres[None, :, None] + dv.reshape(-1)[None, None, :]
    ahead, left = np.broadcast_arrays(ahead, left)
    return np.stack([ahead, left], axis=-1)


def crop(seen: np.ndarray, state: np.ndarray, origin: tuple[float, float], map_cell_m: float, pose: Pose,
         offsets: np.ndarray) -> np.ndarray:
    """The two channels (seen, occupied) of the crop at ``pose``, ``(2, cells, cells)``, from a
    map's seen-floor mask and its cell states (``OCCUPIED`` read at the sample points only), whose
    cell (r, c) spans ``origin + (c, r) · map_cell_m``."""
    cos, sin = math.cos(pose.yaw), math.sin(pose.yaw)
    ahead, left = offsets[..., 0], offsets[..., 1]
    x = pose.x + ahead * cos - left * sin
    y = pose.y + ahead * sin + left * cos
    rows = np.floor((y - origin[1]) / map_cell_m).astype(np.intp)
    cols = np.floor((x - origin[0]) / map_cell_m).astype(np.intp)
    n_r, n_c = seen.shape
    inside = (rows >= 0) & (rows < n_r) & (cols >= 0) & (cols < n_c)
    rows, cols = np.where(inside, rows, 0), np.where(inside, cols, 0)
    occupied = state[rows, cols] == OCCUPIED
    out: np.ndarray = np.stack([seen[rows, cols] & inside, occupied & inside]).mean(axis=-1)
    return out.astype(np.float32)


class EgoGrid:
    """The agent's own map of the episode and its egocentric crop (see the module doc)."""

    def __init__(self, camera: CameraIntrinsics, step_size_m: float, seen_range_m: float,
                 params: EgoGridParams | None = None):
        self.camera = camera
        self.step_size_m = float(step_size_m)
        self.seen_range_m = float(seen_range_m)
        self.p = params or EgoGridParams()
        self.offsets = crop_offsets(self.p)
        self.map: SeenMap | None = None

    def reset(self, frame: Frame) -> np.ndarray:
        from semx.baselines.ownmap import SeenMap

        self.map = SeenMap((frame.pose.x, frame.pose.y), _MapParams(self.p), self.seen_range_m)
        return self.update(frame)

    def update(self, frame: Frame, *, moved: bool = True, collided: bool = False) -> np.ndarray:
        """Integrate a step's frame (``moved=False``: the frame of the step before, e.g. a query)."""
        m = self.map
        assert m is not None, "EgoGrid.reset() first"
        pose = frame.pose
        integrate_step(m, frame, self.camera, ahead_m=self.p.body_m + 0.5 * self.step_size_m, moved=moved,
                       collided=collided)
        return self.features(pose)

    def features(self, pose: Pose) -> np.ndarray:
        m = self.map
        assert m is not None
        grid = crop(m.seen, m.state, m.origin, m.p.cell_m, pose, self.offsets)
        return grid.reshape(-1)
