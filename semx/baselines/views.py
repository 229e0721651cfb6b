"""The camera's footprint on the floor and the floor a pose would bring into view.

* :class:`ViewModel`: the floor a level camera sees from a pose. A floor point at horizontal
  distance ``r`` and bearing ``b`` off the heading is in view when ``|b|`` is inside the half
  horizontal field of view, its forward distance ``r cos b`` is beyond the blind zone (the
  bottom image row meets the floor at ``height_m · fy / cy``) and ``r`` is within the coverage
  radius (``visibility_m``), unless an obstacle stands between.
* :func:`view_gain`: for many positions at once, the area (m²) of weighted floor each of the
  headings would bring into view, ray-cast over a grid (occluders stop a ray). The weights say
  what new floor is worth: 1 for free floor not yet seen, a prior for unknown cells, 0 for seen.
* :func:`view_mask`: the cells in view from one pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from semx.protocols import CameraIntrinsics


@dataclass(frozen=True)
class ViewModel:
    """Where a level camera sees the floor: bearings within ``half_fov`` of the heading, forward
    distance at least ``blind_m``, horizontal distance at most ``radius_m``."""

    half_fov: float  # radians, half the horizontal field of view
    blind_m: float  # forward distance where the bottom image row meets the floor
    radius_m: float  # the coverage metric's visibility radius
    rotation: float  # radians per turn action
    step_m: float  # metres per forward move

    @property
    def headings(self) -> int:
        """Headings the agent can face: the start heading plus whole turns (12 for 30°)."""
        return max(1, int(round(2 * math.pi / self.rotation)))

    def shrunk(self, margin_m: float = 0.15, margin_rad: float = 0.05) -> ViewModel:
        """The part of the view that is surely in view: ``margin_m`` off the radius and the
        blind zone, ``margin_rad`` off each side."""
        return ViewModel(max(0.0, self.half_fov - margin_rad), self.blind_m + margin_m,
                         max(0.0, self.radius_m - margin_m), self.rotation, self.step_m)

    @classmethod
    def from_context(cls, camera: CameraIntrinsics | None, extras: Any, radius_m: float | None = None) -> ViewModel:
        cam = camera or CameraIntrinsics(width=128, height=96, fov_deg=90.0)
        half = math.atan2(cam.cx + 0.5, cam.fx)
        blind = cam.height_m * cam.fy / max(cam.cy, 1e-6)
        r = float(radius_m if radius_m is not None else extras.get("visibility_m", 3.0))
        return cls(half_fov=half, blind_m=blind, radius_m=r,
                   rotation=math.radians(float(extras.get("rotation_deg", 30.0))),
                   step_m=float(extras.get("step_size_m", 0.25)))



@dataclass(frozen=True)
class _RayTable:
    """Ray directions and radial samples shared by every call with the same view and grid."""

    sub: int  # rays per turn
    radii: np.ndarray  # (S,) sample distances
    area: np.ndarray  # (S,) floor area each sample stands for, m²
    offsets: np.ndarray  # (R,) ray offsets within the field of view, in rays
    first: np.ndarray  # (R,) first sample beyond the blind zone for each offset


_TABLES: dict[tuple[float, ...], _RayTable] = {}


def _ray_table(view: ViewModel, cell_m: float, sub: int) -> _RayTable:
    key = (view.half_fov, view.blind_m, view.radius_m, view.rotation, cell_m, float(sub))
    t = _TABLES.get(key)
    if t is None:
        dr = cell_m
        radii = (np.arange(int(math.ceil(view.radius_m / dr))) + 0.5) * dr
        radii = radii[radii <= view.radius_m]
        dtheta = view.rotation / sub
        half = int(math.floor(view.half_fov / dtheta))
        offsets = np.arange(-half, half + 1)
        b = offsets * dtheta
        first = np.searchsorted(radii, view.blind_m / np.maximum(np.cos(b), 1e-6))
        t = _RayTable(sub, radii, radii * dtheta * dr, offsets, first)
        _TABLES[key] = t
    return t


def view_gain(
    weight: np.ndarray,
    occluder: np.ndarray,
    origin: tuple[float, float],
    cell_m: float,
    positions: np.ndarray,
    view: ViewModel,
    yaw0: float,
    *,
    sub: int = 4,
    chunk: int = 256,
    count_occluder: bool = False,
) -> np.ndarray:
    """``(P, K)``: the weighted floor area (m²) in view from each of ``positions`` (P×2, world)
    facing each heading ``yaw0 + k · rotation``. Rays start at the position, stop at the first
    ``occluder`` cell (or the grid's edge; ``count_occluder``: that cell still counts, as the
    surface a ray hits); ``sub`` rays per turn step."""
    t = _ray_table(view, cell_m, sub)
    K = view.headings
    J = K * sub
    phis = yaw0 + np.arange(J) * (view.rotation / sub)
    ux, uy = np.cos(phis), np.sin(phis)
    n_r, n_c = weight.shape
    P = len(positions)
    out = np.zeros((P, K))
    if P == 0:
        return out
    S = len(t.radii)
    w = np.asarray(weight, dtype=np.float32)
    for a in range(0, P, chunk):
        pos = positions[a:a + chunk]
        px = pos[:, 0][:, None, None] + ux[None, :, None] * t.radii[None, None, :]
        py = pos[:, 1][:, None, None] + uy[None, :, None] * t.radii[None, None, :]
        rows = np.floor((py - origin[1]) / cell_m).astype(np.int64)
        cols = np.floor((px - origin[0]) / cell_m).astype(np.int64)
        inside = (rows >= 0) & (rows < n_r) & (cols >= 0) & (cols < n_c)
        rows = np.where(inside, rows, 0)
        cols = np.where(inside, cols, 0)
        blocked = occluder[rows, cols] | ~inside
        hits = np.cumsum(blocked, axis=2)
        vis = (hits - (blocked & inside)) == 0 if count_occluder else hits == 0
        g = w[rows, cols] * vis * t.area[None, None, :]
        # suffix sums along each ray: floor beyond sample s
        suf = np.concatenate([np.cumsum(g[:, :, ::-1], axis=2)[:, :, ::-1], np.zeros(g.shape[:2] + (1,))], axis=2)
        for k in range(K):
            j = (k * sub + t.offsets) % J
            out[a:a + chunk, k] = suf[:, j, np.minimum(t.first, S)].sum(axis=1)
    return out


def view_mask(
    occluder: np.ndarray,
    origin: tuple[float, float],
    cell_m: float,
    pose: tuple[float, float, float],
    view: ViewModel,
    *,
    count_occluder: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the cells in view from ``pose = (x, y, yaw)``: within the field of
    view, beyond the blind zone, within the radius, before the first occluder (included with
    ``count_occluder``)."""
    x, y, yaw = pose
    n_r, n_c = occluder.shape
    rays = max(8, int(math.ceil(2 * view.half_fov * view.radius_m / (0.5 * cell_m))))
    b = np.linspace(-view.half_fov, view.half_fov, rays)
    radii = np.arange(0.5 * cell_m, view.radius_m, 0.5 * cell_m)
    px = x + np.cos(yaw + b)[:, None] * radii[None, :]
    py = y + np.sin(yaw + b)[:, None] * radii[None, :]
    rows = np.floor((py - origin[1]) / cell_m).astype(np.int64)
    cols = np.floor((px - origin[0]) / cell_m).astype(np.int64)
    inside = (rows >= 0) & (rows < n_r) & (cols >= 0) & (cols < n_c)
    rows, cols = np.where(inside, rows, 0), np.where(inside, cols, 0)
    blocked = occluder[rows, cols] | ~inside
    hits = np.cumsum(blocked, axis=1)
    vis = (hits - (blocked & inside)) == 0 if count_occluder else hits == 0
    vis &= (radii[None, :] * np.cos(b)[:, None]) >= view.blind_m
    vis &= inside
    return rows[vis], cols[vis]
