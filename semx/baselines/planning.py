"""What the classical baselines share, in one import: the camera's floor footprint, a map whose
"seen floor" matches the coverage metric, a turn-aware search over the agent's own action
lattice, a vectorised ray-cast estimate of the floor a pose would bring into view, and the
sweep over the headings that gets a wedged agent out.

Each lives in a module of its own:

* :mod:`semx.baselines.views`: :class:`ViewModel` (where a level camera sees the floor),
  :func:`view_gain` (the weighted new floor each of many poses would bring into view) and
  :func:`view_mask` (the cells in view from one pose).
* :mod:`semx.baselines.ownmap`: :class:`SeenMap` (the agent's own occupancy grid, seen floor
  out to the coverage radius, blocked moves), :func:`clearance` and :func:`safe_cells`.
* :mod:`semx.baselines.lattice`: :func:`lattice_search` (fewest actions, moves and turns, to
  every (cell, heading)) and :class:`Lattice`, its result; :func:`subsample` and
  :func:`unique_cells` pick candidate cells from it.
* :mod:`semx.baselines.probing`: :class:`Prober` (a forward move tried in every heading) and
  :func:`move_clearance` (which heading first).
"""

from __future__ import annotations

from semx.baselines.lattice import (
    FORWARD,
    LEFT,
    RIGHT,
    Lattice,
    heading_of,
    lattice_search,
    subsample,
    turn_quanta,
    unique_cells,
)
from semx.baselines.ownmap import SeenMap, clearance, inflate, safe_cells
from semx.baselines.probing import Prober, move_clearance
from semx.baselines.views import ViewModel, view_gain, view_mask

__all__ = [
    "FORWARD", "LEFT", "RIGHT", "Lattice", "Prober", "SeenMap", "ViewModel", "clearance", "heading_of", "inflate",
    "lattice_search", "move_clearance", "safe_cells", "subsample", "turn_quanta", "unique_cells", "view_gain",
    "view_mask",
]
