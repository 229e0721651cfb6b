"""What the classical baselines share: the camera's floor footprint, a map whose "seen floor"
matches the coverage metric, a turn-aware search over the agent's own action lattice and a
vectorised ray-cast estimate of the floor a pose would bring into view.

* :class:`ViewModel`: the floor a level camera sees from a pose. A floor point at horizontal
  distance ``r`` and bearing ``b`` off the heading is in view when ``|b|`` is inside the half
  horizontal field of view, its forward distance ``r cos b`` is beyond the blind zone (the
  bottom image row meets the floor at ``height_m · fy / cy``) and ``r`` is within the coverage
  radius (``visibility_m``), unless an obstacle stands between.
* :class:`SeenMap`: :class:`~semx.perception.mapping.OccupancyMap` whose passable/occupied cells
  come from depth out to ``max_range_m`` but whose *seen floor* stops at ``seen_range_m`` (the
  coverage radius), so that the map calls seen exactly what coverage counts.
* :func:`lattice_search`: the agent moves ``step_size_m`` along its heading or turns by
  ``rotation_deg``; headings are the start heading plus whole turns. A search over states
  (cell, heading) with exact continuous positions gives, for every pose it reaches, the fewest
  actions (moves and turns, a turn optionally weighted) and the action sequence. Nothing here
  approximates turning: facing a way costs what the env charges for it.
* :func:`view_gain`: for many positions at once, the area (m²) of weighted floor each of the
  headings would bring into view, ray-cast over a grid (occluders stop a ray). The weights say
  what new floor is worth: 1 for free floor not yet seen, a prior for unknown cells, 0 for seen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Sequence

import numpy as np

from semx.perception.mapping import (
    FREE,
    OCCUPIED,
    OccupancyMap,
    column_rays,
    dilate,
    free_and_hit_points,
    seen_floor_points,
)
from semx.protocols import CameraIntrinsics, Frame

# ---------------------------------------------------------------------------------------------
# The camera's footprint on the floor
# ---------------------------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------------------------
# The agent's own map
# ---------------------------------------------------------------------------------------------


class SeenMap(OccupancyMap):
    """An occupancy grid (free and occupied out to ``max_range_m``) whose seen floor stops at
    ``seen_range``, the radius the coverage metric counts. ``seen_count`` counts seen cells."""

    def __init__(self, centre: tuple[float, float], params: Any, seen_range: float):
        super().__init__(centre, params)
        self.seen_range = float(seen_range)
        self.seen_count = 0
        #: (row, col, heading) of moves that were blocked; a heading is counted in turns from
        #: ``base_yaw``, the first pose's (the agent only ever faces base_yaw + whole turns)
        self.blocked_moves: set[tuple[int, int, int]] = set()
        self.base_yaw: float | None = None

    def heading_index(self, yaw: float, rotation: float) -> int:
        if self.base_yaw is None:
            self.base_yaw = yaw
        return int(round((yaw - self.base_yaw) / rotation)) % max(1, int(round(2 * math.pi / rotation)))

    def mark_move_blocked(self, x: float, y: float, yaw: float, rotation: float) -> None:
        """A move from (x, y) along ``yaw`` was blocked: no plan makes that move from that cell
        again (the obstacle may be one the camera cannot see, below it in the blind zone)."""
        r, c = self.cell(x, y)
        self.blocked_moves.add((r, c, self.heading_index(yaw, rotation)))

    def blocked_mask(self, yaw: float, rotation: float) -> np.ndarray | None:
        """The blocked moves as a mask over :func:`lattice_search`'s states for a search that
        starts facing ``yaw`` (its heading 0), or None when there are none."""
        if not self.blocked_moves:
            return None
        K = max(1, int(round(2 * math.pi / rotation)))
        offset = self.heading_index(yaw, rotation)
        mask = np.zeros(self.n * self.n * K, dtype=bool)
        for r, c, k in self.blocked_moves:
            if 0 <= r < self.n and 0 <= c < self.n:
                mask[(r * self.n + c) * K + (k - offset) % K] = True
        return mask

    def integrate(self, frame: Frame, camera: CameraIntrinsics) -> None:
        p = self.p
        rays = column_rays(frame.depth, frame.pose, camera)
        free, hits = free_and_hit_points(rays, p.max_range_m, step=p.cell_m * 0.5)
        r, c = self._cells(seen_floor_points(rays, self.seen_range, step=p.cell_m * 0.5))
        self.seen[r, c] = True
        r, c = self._cells(free)
        known_occ = self.state[r, c] == OCCUPIED
        self.state[r[~known_occ], c[~known_occ]] = FREE
        r, c = self._cells(hits)
        self.state[r, c] = OCCUPIED
        ar, ac = self.cell(frame.pose.x, frame.pose.y)
        if 0 <= ar < self.n and 0 <= ac < self.n:
            self.state[ar, ac] = FREE
        self.seen_count = int(self.seen.sum())


def inflate(mask: np.ndarray, cells: int) -> np.ndarray:
    """``mask`` grown by ``cells`` cells (8-connected)."""
    out = mask
    for _ in range(max(0, cells)):
        out = dilate(out)
    return out


def clearance(occupied: np.ndarray, cell_m: float) -> np.ndarray:
    """Distance (m) from each cell's centre to the nearest occupied cell's centre."""
    import cv2

    if not occupied.any():
        return np.full(occupied.shape, np.inf)
    d = cv2.distanceTransform((~occupied).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.asarray(d, dtype=np.float64) * cell_m


def safe_cells(
    m: OccupancyMap,
    radius_m: float,
    *,
    near: tuple[float, float] | None = None,
    near_m: float = 0.0,
    near_clearance_m: float = 0.0,
) -> np.ndarray:
    """Known-free cells whose centre lies more than ``radius_m`` from every occupied cell's
    centre. Within ``near_m`` of ``near`` (the agent) the free cells with more than
    ``near_clearance_m`` count too, so that an agent that stands closer to a wall than the
    margin can still move away from it (a blocked move marks the cell it hit occupied); only
    while the agent's own cell is not safe."""
    free = m.state == FREE
    clear = clearance(m.state == OCCUPIED, m.p.cell_m)
    out: np.ndarray = free & (clear > radius_m)
    if near is not None and near_m > 0:
        r, c = m.cell(*near)
        if 0 <= r < m.n and 0 <= c < m.n and out[r, c]:
            return out
        k = int(math.ceil(near_m / m.p.cell_m))
        r0, r1, c0, c1 = max(0, r - k), min(m.n, r + k + 1), max(0, c - k), min(m.n, c + k + 1)
        rr, cc = np.mgrid[r0:r1, c0:c1]
        close = np.hypot(rr - r, cc - c) * m.p.cell_m <= near_m
        out[r0:r1, c0:c1] |= close & free[r0:r1, c0:c1] & (clear[r0:r1, c0:c1] > near_clearance_m)
    return out


# ---------------------------------------------------------------------------------------------
# The action lattice
# ---------------------------------------------------------------------------------------------

LEFT, FORWARD, RIGHT = 0, 1, 2  # Action values of the moves (semx.protocols.Action)


@dataclass
class Lattice:
    """The states a :func:`lattice_search` settled, in the order it settled them.

    ``cost`` is in quanta (``move_q`` per move, ``turn_q`` per turn); ``steps`` counts actions;
    ``k`` the heading index (0: the start heading, +1 per left turn); ``x``, ``y`` the exact
    position reached; ``parent`` the index of the state before (-1 for the start) and
    ``action`` the action from there."""

    cost: np.ndarray
    steps: np.ndarray
    k: np.ndarray
    x: np.ndarray
    y: np.ndarray
    rc: np.ndarray  # (N, 2) cell of each state in the map
    parent: np.ndarray
    action: np.ndarray
    move_q: int
    turn_q: int
    headings: int
    yaw0: float
    rotation: float
    goal_index: int = -1  # the first goal state settled, when a goal was given

    def __len__(self) -> int:
        return len(self.cost)

    def heading(self, i: int) -> float:
        """The heading of state ``i``, radians."""
        return self.yaw0 + int(self.k[i]) * self.rotation

    def actions_to(self, i: int) -> list[int]:
        """The actions from the start to state ``i``."""
        out: list[int] = []
        while i > 0 and self.parent[i] >= 0:
            out.append(int(self.action[i]))
            i = int(self.parent[i])
        out.reverse()
        return out


def turn_quanta(turn_cost: float) -> tuple[int, int]:
    """Integer costs (move, turn) whose ratio is ``turn_cost`` (to a quarter)."""
    f = Fraction(turn_cost).limit_denominator(4)
    if f <= 0:
        return 1, 0
    return f.denominator, f.numerator


def _forward(
    ok: np.ndarray, origin: tuple[float, float], cell_m: float,
    x: np.ndarray, y: np.ndarray, dx: np.ndarray, dy: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where a move from (x, y) by (dx, dy) ends, its cell, and whether its end and midpoint
    lie on ``ok`` cells (cells outside the grid are 0 and never ok)."""
    n_r, n_c = ok.shape
    nx, ny = x + dx, y + dy
    nr = np.floor((ny - origin[1]) / cell_m).astype(np.int64)
    nc = np.floor((nx - origin[0]) / cell_m).astype(np.int64)
    mr = np.floor((y + 0.5 * dy - origin[1]) / cell_m).astype(np.int64)
    mc = np.floor((x + 0.5 * dx - origin[0]) / cell_m).astype(np.int64)
    inside = (nr >= 0) & (nr < n_r) & (nc >= 0) & (nc < n_c) & (mr >= 0) & (mr < n_r) & (mc >= 0) & (mc < n_c)
    nr, nc, mr, mc = (np.where(inside, a, 0) for a in (nr, nc, mr, mc))
    can = inside & ok[nr, nc] & ok[mr, mc]
    return nx, ny, nr, nc, can


def _first_goal(goal: np.ndarray | None, rr: np.ndarray, cc: np.ndarray, st: np.ndarray,
                me: np.ndarray, exclude_start: bool) -> int:
    """The index of the first of these settled states on a goal cell, or -1."""
    if goal is None:
        return -1
    hit = goal[rr, cc]
    if exclude_start:
        hit &= st > 0
    return int(me[np.argmax(hit)]) if hit.any() else -1


@dataclass
class _Search:
    """What one :func:`lattice_search` shares with :func:`_expand`: the grid, the action costs,
    the best cost found per state and the buckets of states still to settle, by cost."""

    ok: np.ndarray
    origin: tuple[float, float]
    cell_m: float
    n_c: int
    headings: int
    move_q: int
    turn_q: int
    dx: np.ndarray
    dy: np.ndarray
    best: np.ndarray
    buckets: dict[int, list[tuple[np.ndarray, ...]]]
    blocked: np.ndarray | None = None  # states whose forward move is forbidden

    def push(self, cost: int, arrs: tuple[np.ndarray, ...]) -> None:
        self.buckets.setdefault(cost, []).append(arrs)


def _expand(s: _Search, cost: int, st1: np.ndarray, kk1: np.ndarray, xx1: np.ndarray, yy1: np.ndarray,
            rr1: np.ndarray, cc1: np.ndarray, me1: np.ndarray) -> None:
    """Queue the turns and the forward move out of these settled states (``me1`` their indices)
    wherever they improve on the best cost known."""
    best, K, tq, mq = s.best, s.headings, s.turn_q, s.move_q
    base = (rr1 * s.n_c + cc1) * K
    if tq:
        for turn, dk in ((LEFT, 1), (RIGHT, -1)):
            k2 = (kk1 + dk) % K
            i2 = base + k2
            better = best[i2] > cost + tq
            if better.any():
                best[i2[better]] = cost + tq
                s.push(cost + tq, (i2[better], st1[better] + 1, k2[better], xx1[better], yy1[better],
                                   rr1[better], cc1[better], me1[better], np.full(int(better.sum()), turn)))
    nx, ny, nr_, nc_, can = _forward(s.ok, s.origin, s.cell_m, xx1, yy1, s.dx[kk1], s.dy[kk1])
    if s.blocked is not None:
        can &= ~s.blocked[base + kk1]
    i2 = (nr_ * s.n_c + nc_) * K + kk1
    can &= best[i2] > cost + mq
    if can.any():
        # several moves may land on one state in this round: the first one wins
        i2c = i2[can]
        best[i2c] = cost + mq
        s.push(cost + mq, (i2c, st1[can] + 1, kk1[can], nx[can], ny[can], nr_[can], nc_[can],
                           me1[can], np.full(int(can.sum()), FORWARD)))


def _settle(s: _Search, done: np.ndarray, out: dict[str, list[np.ndarray]], cost: int, settled: int
            ) -> tuple[np.ndarray, ...] | None:
    """Settle the states queued at ``cost`` that are still the best known and not settled yet
    (the first of several landing on one state), appending them to ``out``; their
    ``(steps, k, x, y, r, c, index)`` arrays, or None when none is left."""
    parts = s.buckets.pop(cost)
    idx, st, kk, xx, yy, rr, cc, par, act = (np.concatenate(a) for a in zip(*parts))
    keep = ~done[idx] & (s.best[idx] == cost)
    idx, st, kk, xx, yy, rr, cc, par, act = (a[keep] for a in (idx, st, kk, xx, yy, rr, cc, par, act))
    if not len(idx):
        return None
    idx, first = np.unique(idx, return_index=True)
    st, kk, xx, yy, rr, cc, par, act = (a[first] for a in (st, kk, xx, yy, rr, cc, par, act))
    done[idx] = True
    me = np.arange(settled, settled + len(idx))
    for key, a in zip(("cost", "steps", "k", "x", "y", "r", "c", "parent", "action"),
                      (np.full(len(idx), cost), st, kk, xx, yy, rr, cc, par, act)):
        out[key].append(a)
    return st, kk, xx, yy, rr, cc, me


def lattice_search(
    safe: np.ndarray,
    origin: tuple[float, float],
    cell_m: float,
    start: tuple[float, float, float],
    view: ViewModel,
    *,
    turn_cost: float = 1.0,
    max_steps: int = 60,
    goal: np.ndarray | None = None,
    exclude_start_goal: bool = True,
    blocked: np.ndarray | None = None,
) -> Lattice:
    """Cheapest action sequences from ``start = (x, y, yaw)`` to every (cell, heading) over the
    ``safe`` cells (the start's own cell always counts as safe), up to ``max_steps`` actions.

    A move is kept when its end and its midpoint lie on safe cells, and not from a state in
    ``blocked`` (a mask over ``(row · cols + col) · K + k``). With ``goal`` (a cell mask) it stops
    at the first settled state on a goal cell (``goal_index``), the start not counted when
    ``exclude_start_goal``."""
    n_r, n_c = safe.shape
    K = view.headings
    mq, tq = turn_quanta(turn_cost)
    x0, y0, yaw0 = start
    r0 = int(math.floor((y0 - origin[1]) / cell_m))
    c0 = int(math.floor((x0 - origin[0]) / cell_m))
    ok = safe.copy()
    if 0 <= r0 < n_r and 0 <= c0 < n_c:
        ok[r0, c0] = True
    dirs = yaw0 + np.arange(K) * view.rotation
    dx, dy = view.step_m * np.cos(dirs), view.step_m * np.sin(dirs)
    best = np.full(n_r * n_c * K, np.iinfo(np.int32).max, dtype=np.int32)
    done = np.zeros(n_r * n_c * K, dtype=bool)
    out: dict[str, list[np.ndarray]] = {k: [] for k in ("cost", "steps", "k", "x", "y", "r", "c", "parent", "action")}
    # buckets: cost -> list of candidate arrays (idx, steps, k, x, y, r, c, parent, action)
    buckets: dict[int, list[tuple[np.ndarray, ...]]] = {}
    search, settled = _Search(ok, origin, cell_m, n_c, K, mq, tq, dx, dy, best, buckets, blocked), 0
    idx0 = (r0 * n_c + c0) * K if (0 <= r0 < n_r and 0 <= c0 < n_c) else 0
    search.push(0, (np.array([idx0]), np.array([0]), np.array([0]), np.array([x0]), np.array([y0]),
             np.array([r0]), np.array([c0]), np.array([-1]), np.array([-1])))
    best[idx0] = 0
    max_cost = max_steps * max(mq, tq if tq else mq)
    goal_index = -1
    cost = 0
    while buckets and cost <= max_cost:
        if cost not in buckets:
            cost += 1
            continue
        now = _settle(search, done, out, cost, settled)
        if now is not None:
            st, kk, xx, yy, rr, cc, me = now
            settled += len(me)
            goal_index = _first_goal(goal, rr, cc, st, me, exclude_start_goal)
            if goal_index >= 0:
                break
            more = st < max_steps
            if more.any():
                _expand(search, cost, *(a[more] for a in (st, kk, xx, yy, rr, cc, me)))
        cost += 1
    return _lattice(out, search, float(yaw0), view.rotation, goal_index)


def _lattice(out: dict[str, list[np.ndarray]], s: _Search, yaw0: float, rotation: float, goal_index: int) -> Lattice:
    """The settled states of a search, in settling order, as a :class:`Lattice`."""
    def cat(key: str, dtype: Any) -> np.ndarray:
        return np.concatenate(out[key]).astype(dtype) if out[key] else np.zeros(0, dtype)

    return Lattice(
        cost=cat("cost", np.int32), steps=cat("steps", np.int32), k=cat("k", np.int32),
        x=cat("x", np.float64), y=cat("y", np.float64),
        rc=np.stack([cat("r", np.int64), cat("c", np.int64)], axis=1),
        parent=cat("parent", np.int64), action=cat("action", np.int64),
        move_q=s.move_q, turn_q=s.turn_q, headings=s.headings, yaw0=yaw0, rotation=rotation, goal_index=goal_index,
    )


# ---------------------------------------------------------------------------------------------
# Expected new floor in view
# ---------------------------------------------------------------------------------------------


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


def subsample(rc: np.ndarray, stride: int) -> np.ndarray:
    """Indices of the rows of ``rc`` (cells) on a coarse grid of ``stride`` cells."""
    if stride <= 1:
        return np.arange(len(rc))
    keep = (rc[:, 0] % stride == 0) & (rc[:, 1] % stride == 0)
    return np.nonzero(keep)[0]


def unique_cells(rc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct cells of ``rc`` and, for each row, the index of its cell among them."""
    if not len(rc):
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
    u, inv = np.unique(rc, axis=0, return_inverse=True)
    return u, inv.reshape(-1)


def heading_of(yaw0: float, k: Sequence[int] | np.ndarray, rotation: float) -> np.ndarray:
    return yaw0 + np.asarray(k) * rotation


# ---------------------------------------------------------------------------------------------
# Trying every heading when the map shows no way out
# ---------------------------------------------------------------------------------------------


class Prober:
    """Tries a forward move in each heading in turn until one moves: the heading it faces (unless
    ``scores`` says that move was blocked before), then the most open by ``scores`` (the map's
    clearance ahead, :func:`move_clearance`), ties the fewest turns away, turning the short way.

    For a start pose wedged between obstacles, where the map (walls inflated by the body's
    radius) shows no free move although one exists: a blocked try marks nothing here (the
    caller's map marks the cell it hit and the move); a try that moves ends the sweep.
    ``active`` while a sweep is under way; :meth:`next` returns None once every heading was
    tried from here."""

    def __init__(self, view: ViewModel):
        self.view = view
        self.active = False
        self.tried: set[int] = set()
        self.here: tuple[float, float] | None = None
        self.yaw0 = 0.0
        self.scores = np.zeros(view.headings)

    def start(self, x: float, y: float, yaw: float, scores: np.ndarray | None = None) -> None:
        """Start a sweep here; ``scores[k]`` rates heading ``yaw + k · rotation`` (higher first)."""
        self.active, self.tried, self.here, self.yaw0 = True, set(), (x, y), yaw
        self.scores = np.zeros(self.view.headings) if scores is None else np.asarray(scores, float)

    def stop(self) -> None:
        self.active = False

    def next(self, x: float, y: float, yaw: float) -> int | None:
        """The next action of the sweep, or None (moved away, or every heading tried)."""
        if not self.active or self.here is None:
            return None
        if abs(x - self.here[0]) + abs(y - self.here[1]) > 1e-6:
            self.active = False  # a try moved: the sweep is over
            return None
        K = self.view.headings
        k = int(round((yaw - self.yaw0) / self.view.rotation)) % K
        left = [j for j in range(K) if j not in self.tried]
        if not left:
            self.active = False
            return None

        def turns(j: int) -> int:
            return min((j - k) % K, (k - j) % K)

        # the heading it faces first (where its plan was heading), unless that move was blocked
        # before; then the most open
        best = max(left, key=lambda j: (j == 0 and bool(self.scores[0] >= 0), round(float(self.scores[j]), 1), -turns(j)))
        if best == k:
            self.tried.add(k)
            return FORWARD
        return LEFT if (best - k) % K <= (k - best) % K else RIGHT


def move_clearance(m: OccupancyMap, x: float, y: float, yaw0: float, view: ViewModel,
                   visited: set[tuple[int, int]] | None = None) -> np.ndarray:
    """``(K,)``: for each heading ``yaw0 + k · rotation``, the map's clearance (m) at the worse of
    a move's midpoint and end; -0.5 where the move ends on a ``visited`` cell (back where it came
    from: tried after the others), -1 outside the map or where that move was blocked before."""
    clear = clearance(m.state == OCCUPIED, m.p.cell_m)
    blocked: set[tuple[int, int, int]] = getattr(m, "blocked_moves", set())
    here = m.cell(x, y)
    out = np.zeros(view.headings)
    for k in range(view.headings):
        yaw = yaw0 + k * view.rotation
        if blocked and isinstance(m, SeenMap) and (*here, m.heading_index(yaw, view.rotation)) in blocked:
            out[k] = -1.0
            continue
        worst = 10.0
        for f in (0.5, 1.0):
            r, c = m.cell(x + f * view.step_m * math.cos(yaw), y + f * view.step_m * math.sin(yaw))
            if not (0 <= r < m.n and 0 <= c < m.n):
                worst = -1.0
                break
            worst = min(worst, float(clear[r, c]))
        if worst >= 0 and visited and (r, c) in visited and (r, c) != here:
            worst = -0.5
        out[k] = worst
    return out
