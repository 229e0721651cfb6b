"""A turn-aware search over the agent's own action lattice.

The agent moves ``step_size_m`` along its heading or turns by ``rotation_deg``; headings are
the start heading plus whole turns. :func:`lattice_search`, a search over states
(cell, heading) with exact continuous positions, gives for every pose it reaches the fewest
actions (moves and turns, a turn optionally weighted) and the action sequence. Nothing here
approximates turning: facing a way costs what the env charges for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Sequence

import numpy as np

from semx.baselines.views import ViewModel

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


def subsample(rc: np.ndarray, stride: int) -> np.ndarray:
    """Indices of the rows of ``rc`` (cells) on a coarse grid of ``stride`` cells."""
    if stride <= 1:
        return np.arange(len(rc))
    keep = (rc[:, 0] % stride == 0) & (rc[:, 1] % stride == 0)
    return np.nonzero(keep)[0]


def unique_cells(rc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct cells of ``rc`` and, for each row, the index of its cell among them: what
    ``np.unique(rc, axis=0, return_inverse=True)`` returns, in its order, from one integer key
    per cell (about 20 times faster than sorting rows)."""
    if not len(rc):
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
    lo = rc.min(axis=0)
    span = int(rc[:, 1].max() - lo[1]) + 1
    key = (rc[:, 0] - lo[0]).astype(np.int64) * span + (rc[:, 1] - lo[1])
    keys, inv = np.unique(key, return_inverse=True)  # row-major keys sort as the rows do
    u = np.stack([keys // span + lo[0], keys % span + lo[1]], axis=1).astype(rc.dtype, copy=False)
    return u, inv.reshape(-1)


def state_gains(gain: np.ndarray, n_cells: int, keep: np.ndarray, inv: np.ndarray, lat: Lattice,
                headings: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The view gain of each lattice state past the start whose cell is a candidate: ``gain``
    holds one row per kept candidate cell (``keep`` indexes the ``n_cells`` unique cells, ``inv``
    maps each state to its cell) and one column per view heading. ``(state indices, gains)``,
    or None when no state qualifies."""
    slot = np.full(n_cells, -1)
    slot[keep] = np.arange(len(keep))
    s = slot[inv]
    ok = (s >= 0) & (lat.steps > 0)
    if not ok.any():
        return None
    idx = np.nonzero(ok)[0]
    return idx, gain[s[idx], lat.k[idx] % headings]


def heading_of(yaw0: float, k: Sequence[int] | np.ndarray, rotation: float) -> np.ndarray:
    return np.asarray(yaw0 + np.asarray(k) * rotation, dtype=np.float64)


def far_state(lat: Lattice, x: float, y: float, wander_steps: int, cell_m: float,
              rng: np.random.Generator) -> int | None:
    """A state of ``lat`` at least ``wander_steps // 2`` actions away, off (x, y), among those
    within ``cell_m`` of the farthest, drawn by ``rng``; None when no state leaves (x, y)."""
    far = np.nonzero(lat.steps >= max(1, wander_steps // 2))[0]
    far = far[np.hypot(lat.x[far] - x, lat.y[far] - y) > 1e-6]
    if not len(far):
        return None
    d = np.hypot(lat.x[far] - x, lat.y[far] - y)
    best = far[d >= d.max() - cell_m]
    return int(best[int(rng.integers(len(best)))])
