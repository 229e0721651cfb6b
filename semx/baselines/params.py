"""The tuning the map-based baselines share, declared once.

* :class:`GridParams`: the cell of the grid a baseline plans on (every map-based baseline).
* :class:`OwnMapParams`: the map an explorer builds from its own depth frames
  (:class:`~semx.baselines.ownmap.SeenMap`) and how it gets unstuck (``frontier``, ``nbv``).
* :class:`ViewpointParams`: how a viewpoint planner picks and plays towards a pose (``nbv``,
  ``privileged-tour``).

A baseline's ``Params`` subclasses the ones it uses; :class:`GridParams` is the only one that
subclasses the plugin-params base (:class:`~semx.config.base.PluginParams`), so every ``Params``
shares its configuration.
"""

from __future__ import annotations

from pydantic import Field

from semx.config.base import PluginParams


class GridParams(PluginParams):
    """The cell of the grid a baseline plans on."""

    cell_m: float = Field(0.1, gt=0.0, le=1.0, description="Cell size of its map (the one it scores views on), metres.")


class OwnMapParams(GridParams):
    """The map an explorer builds from its own depth frames, and how it gets unstuck."""

    extent_m: float = Field(32.0, gt=0.0, le=500.0, description="Side of its square map, centred on the start pose, metres.")
    max_range_m: float = Field(4.0, gt=0.0, le=100.0, description="Depth used for passable and occupied cells, metres.")
    seen_range_m: float | None = Field(None, gt=0.0, le=100.0, description="Radius of its seen-floor map (and of a view's gain), metres; null: the coverage metric's visibility_m.")
    robot_radius_m: float = Field(0.2, ge=0.0, le=2.0, description="It plans through cells whose centre is farther than this (plus half a cell) from any occupied cell, metres.")
    stuck_steps: int = Field(6, ge=1, le=10_000, description="Steps without moving and without new seen floor after which it drops its plan and what it aimed at.")
    wander_steps: int = Field(12, ge=1, le=1000, description="With nothing left to explore it walks to a reachable cell about this many actions away rather than turning on the spot.")
    probe_steps: int = Field(12, ge=1, le=10_000, description="After this many steps without moving (the last 3 without new seen floor), or when its map shows no free move, it tries a move in every heading in turn.")


class ViewpointParams(GridParams):
    """How a viewpoint planner picks a pose and plays towards it."""

    replan_every: int = Field(2, ge=1, le=1000, description="Actions played towards the chosen pose before it plans again.")
    stride: int = Field(2, ge=1, le=20, description="Candidate cells lie on a grid of this many map cells.")
    step_bias: float = Field(2.0, ge=0.0, le=1000.0, description="Score of a pose: new floor / (actions + step_bias).")
