"""D* Lite: replanning on a C-space that changes a little between replans, from a moving start.

Koenig & Likhachev, "D* Lite" (AAAI 2002), the optimised version (their Figure 4): the search
runs backwards, from the goal, keeping for every cell g (its cost to the goal as last settled)
and rhs (the one-step look-ahead, min over its successors s' of c(s, s') + g(s')); a priority
queue holds the cells where the two differ, keyed by
``[min(g, rhs) + h(start, s) + km; min(g, rhs)]``. When cells change, only the cells whose
outgoing steps changed get their rhs recomputed, and the search settles again only as far as
the current start needs (cells keyed below the start's); a start that moved adds the
heuristic distance it moved to ``km`` instead of re-keying the queue.

The step costs are `server.planning.astar`'s exactly: a step costs its length (1 straight,
`diagonal` diagonal) times ``1 + penalty[entered cell]``, never into a blocked cell, and a
diagonal step needs both side cells free. The heuristic (octile, Euclidean or Chebyshev, from
the start) is consistent for these costs, so the cost found is the optimal one, the same as a
full A* search's (tested on random changes against `astar.plan`); paths of equal cost may differ.

`DStarLite` keeps the search between calls (pure state: arrays in, `PlanResult` out). The caller
tells it which windows of the C-space changed since its last call (`MapSpace.changes_since`);
a new goal, another array (grown or rebuilt map) or settings start afresh. What it cannot
answer cheaply it hands to `astar.plan` (a blocked goal to be moved, a start and goal in
different components), so answers and errors are `plan`'s.

The queue is a binary heap of (k1, k2, cell) with lazy deletion: a per-cell stamp marks the
entry that is current; older entries are skipped when they come to the top.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numba
import numpy as np
import numpy.typing as npt

from server.planning import astar
from server.planning.astar import HEURISTICS, PlanResult, cell_heuristic, finish_plan
from server.planning.config import PlannerConfig
from server.planning.cspace import BoolArray, CellWindow, CSpace, F32Array
from server.planning.frames import in_bounds, world_to_grid

F64Array = npt.NDArray[np.float64]
I64Array = npt.NDArray[np.int64]
U32Array = npt.NDArray[np.uint32]
U8Array = npt.NDArray[np.uint8]

_INF = np.inf
_DONE, _BUDGET, _NO_PATH = 0, 1, 2

DEFAULT_BUDGET = 400_000
"""Cells a replan settles before it asks the C-space's components whether start and goal are
connected at all (a search that cannot reach the start would settle the goal's whole
component)."""


@numba.njit(cache=True)
def _h(a: int, b: int, w2: int, kind: int) -> float:
    ar = a // w2
    br = b // w2
    dr = abs(ar - br)
    dc = abs((a - ar * w2) - (b - br * w2))
    return cell_heuristic(dr, dc, kind)


@numba.njit(cache=True)
def _step_cost(blk: np.ndarray, pen: np.ndarray, s: int, k: int, w2: int, diagonal: float) -> float:
    """Cost of the step from padded cell s in direction k (0-3 straight N S W E, 4-7 NW NE SW
    SE); inf into or from a blocked cell or across a blocked corner."""
    if k == 0:
        v = s - w2
    elif k == 1:
        v = s + w2
    elif k == 2:
        v = s - 1
    elif k == 3:
        v = s + 1
    elif k == 4:
        v = s - w2 - 1
    elif k == 5:
        v = s - w2 + 1
    elif k == 6:
        v = s + w2 - 1
    else:
        v = s + w2 + 1
    if blk[s] or blk[v]:
        return _INF
    if k < 4:
        return float(1.0 + pen[v])
    # side cells: (row of v, column of s) and (row of s, column of v)
    dr = w2 if k >= 6 else -w2
    dc = 1 if (k == 5 or k == 7) else -1
    if blk[s + dr] or blk[s + dc]:
        return _INF
    return float(diagonal * (1.0 + pen[v]))


@numba.njit(cache=True)
def _offset(k: int, w2: int) -> int:
    if k == 0:
        return -w2
    if k == 1:
        return w2
    if k == 2:
        return -1
    if k == 3:
        return 1
    if k == 4:
        return -w2 - 1
    if k == 5:
        return -w2 + 1
    if k == 6:
        return w2 - 1
    return w2 + 1


@numba.njit(cache=True)
def _best_rhs(
    blk: np.ndarray, pen: np.ndarray, g: F64Array, s: int, w2: int, diagonal: float
) -> float:
    best = _INF
    if blk[s]:
        return best
    for k in range(8):
        c = _step_cost(blk, pen, s, k, w2, diagonal)
        if c < _INF:
            v = g[s + _offset(k, w2)] + c
            if v < best:
                best = v
    return best


@numba.njit(cache=True)
def _less(a1: float, a2: float, b1: float, b2: float) -> bool:
    return a1 < b1 or (a1 == b1 and a2 < b2)


@numba.njit(cache=True)
def _sift_up(hk1: F64Array, hk2: F64Array, hid: I64Array, i: int) -> None:
    k1, k2, e = hk1[i], hk2[i], hid[i]
    while i > 0:
        p = (i - 1) >> 1
        if not _less(k1, k2, hk1[p], hk2[p]):
            break
        hk1[i], hk2[i], hid[i] = hk1[p], hk2[p], hid[p]
        i = p
    hk1[i], hk2[i], hid[i] = k1, k2, e


@numba.njit(cache=True)
def _sift_down(hk1: F64Array, hk2: F64Array, hid: I64Array, size: int, i: int) -> None:
    k1, k2, e = hk1[i], hk2[i], hid[i]
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and _less(hk1[c + 1], hk2[c + 1], hk1[c], hk2[c]):
            c += 1
        if not _less(hk1[c], hk2[c], k1, k2):
            break
        hk1[i], hk2[i], hid[i] = hk1[c], hk2[c], hid[c]
        i = c
    hk1[i], hk2[i], hid[i] = k1, k2, e


@numba.njit(cache=True)
def _live(hid: I64Array, i: int, stamp: U32Array) -> bool:
    """Heap entry i is its cell's current one (else it is stale: skipped)."""
    e = hid[i]
    s = e >> 32
    return bool(stamp[s] != 0 and np.uint32(e & 0xFFFFFFFF) == stamp[s])


@numba.njit(cache=True)
def _room(
    hk1: F64Array, hk2: F64Array, hid: I64Array, size: int, stamp: U32Array, need: int
) -> tuple[F64Array, F64Array, I64Array, int]:
    """The heap with room for `need` more entries: stale entries dropped (in place) if they
    are at least half, else also moved into arrays twice as large."""
    if size + need <= hk1.shape[0]:
        return hk1, hk2, hid, size
    live = 0
    for i in range(size):
        if _live(hid, i, stamp):
            live += 1
    n1, n2, nid = hk1, hk2, hid
    if live > size // 2 or live + need > hk1.shape[0]:
        cap = 2 * hk1.shape[0] + need
        n1 = np.empty(cap, dtype=np.float64)
        n2 = np.empty(cap, dtype=np.float64)
        nid = np.empty(cap, dtype=np.int64)
    j = 0
    for i in range(size):
        if _live(hid, i, stamp):
            n1[j], n2[j], nid[j] = hk1[i], hk2[i], hid[i]
            j += 1
    for i in range(j // 2 - 1, -1, -1):
        _sift_down(n1, n2, nid, j, i)
    return n1, n2, nid, j


@numba.njit(cache=True)
def _queue(
    hk1: F64Array,
    hk2: F64Array,
    hid: I64Array,
    size: int,
    stamp: U32Array,
    g: F64Array,
    rhs: F64Array,
    s: int,
    start: int,
    w2: int,
    kind: int,
    km: float,
) -> int:
    """UpdateVertex: s queued with its current key if inconsistent, else taken out (its
    entries go stale); the heap must have room for one more. Returns the heap size."""
    if g[s] == rhs[s]:
        stamp[s] = 0
        return size
    m = min(g[s], rhs[s])
    st = stamp[s] + np.uint32(1)
    if st == 0:
        st = np.uint32(1)
    stamp[s] = st
    hk1[size] = m + _h(start, s, w2, kind) + km
    hk2[size] = m
    hid[size] = (np.int64(s) << 32) | np.int64(st)
    _sift_up(hk1, hk2, hid, size)
    return size + 1


@numba.njit(cache=True)
def _search(
    blk: U8Array,
    pen: F32Array,
    g: F64Array,
    rhs: F64Array,
    stamp: U32Array,
    hk1: F64Array,
    hk2: F64Array,
    hid: I64Array,
    size: int,
    w2: int,
    start: int,
    goal: int,
    km: float,
    kind: int,
    diagonal: float,
    budget: int,
    touched: I64Array,
) -> tuple[int, int, int, F64Array, F64Array, I64Array]:
    """The `touched` cells' rhs recomputed (their steps changed), then ComputeShortestPath:
    until the least key is not below the start's and the start is consistent, the queue is
    empty (no path) or `budget` cells were settled. `stamp[s]` names s's current heap entry
    (0: not queued).

    Returns (status, heap size, cells settled, the heap arrays: new ones if they grew)."""
    for i in range(touched.shape[0]):
        s = touched[i]
        hk1, hk2, hid, size = _room(hk1, hk2, hid, size, stamp, 1)
        if s != goal:
            rhs[s] = _best_rhs(blk, pen, g, s, w2, diagonal)
        size = _queue(hk1, hk2, hid, size, stamp, g, rhs, s, start, w2, kind, km)
    settled = 0
    while True:
        while size > 0 and not _live(hid, 0, stamp):
            size -= 1
            if size > 0:
                hk1[0], hk2[0], hid[0] = hk1[size], hk2[size], hid[size]
                _sift_down(hk1, hk2, hid, size, 0)
        if size == 0:
            status = _DONE if g[start] < _INF else _NO_PATH
            break
        ms = min(g[start], rhs[start])
        top1, top2 = hk1[0], hk2[0]
        if not (_less(top1, top2, ms + km, ms) or rhs[start] != g[start]):
            status = _DONE
            break
        if settled >= budget:
            status = _BUDGET
            break
        u = hid[0] >> 32
        size -= 1
        if size > 0:
            hk1[0], hk2[0], hid[0] = hk1[size], hk2[size], hid[size]
            _sift_down(hk1, hk2, hid, size, 0)
        stamp[u] = 0
        hk1, hk2, hid, size = _room(hk1, hk2, hid, size, stamp, 9)
        gu, ru = g[u], rhs[u]
        mu = min(gu, ru)
        if _less(top1, top2, mu + _h(start, u, w2, kind) + km, mu):
            # key out of date (the start moved since it was queued): queue it again
            size = _queue(hk1, hk2, hid, size, stamp, g, rhs, u, start, w2, kind, km)
            continue
        settled += 1
        if gu > ru:
            # overconsistent: settle it, and tell its predecessors
            g[u] = ru
            for k in range(8):
                s = u + _offset(k, w2)
                if blk[s] or s == goal:
                    continue
                # the step from s into u goes the opposite way of k
                c = _step_cost(blk, pen, s, (k ^ 1) if k < 4 else 11 - k, w2, diagonal)
                if c < _INF and ru + c < rhs[s]:
                    rhs[s] = ru + c
                    size = _queue(hk1, hk2, hid, size, stamp, g, rhs, s, start, w2, kind, km)
        else:
            # underconsistent: unsettle it; it and its predecessors look again
            g[u] = _INF
            for k in range(9):
                s = u if k == 8 else u + _offset(k, w2)
                if blk[s] and s != u:
                    continue
                if s != goal:
                    rhs[s] = _best_rhs(blk, pen, g, s, w2, diagonal)
                size = _queue(hk1, hk2, hid, size, stamp, g, rhs, s, start, w2, kind, km)
    return status, size, settled, hk1, hk2, hid


@numba.njit(cache=True)
def _sync(
    blk: np.ndarray,
    pen: np.ndarray,
    blocked: BoolArray,
    penalty: F32Array,
    windows: I64Array,
    w2: int,
    mark: np.ndarray,
) -> I64Array:
    """Copy the changed cells of the windows ((N, 4) rows r0, c0, r1, c1) into the padded
    copies; returns the padded cells whose outgoing steps may have changed (each changed cell
    and its 8 neighbours, once each)."""
    out = np.empty(1024, dtype=np.int64)
    n = 0
    h, w = blocked.shape
    for i in range(windows.shape[0]):
        r0 = max(windows[i, 0], 0)
        c0 = max(windows[i, 1], 0)
        r1 = min(windows[i, 2], h)
        c1 = min(windows[i, 3], w)
        for r in range(r0, r1):
            base = (r + 1) * w2 + 1
            for c in range(c0, c1):
                x = base + c
                b = 1 if blocked[r, c] else 0
                p = np.float32(0.0) if b else penalty[r, c]
                if blk[x] == b and pen[x] == p:
                    continue
                blk[x] = b
                pen[x] = p
                for dr in (-w2, 0, w2):
                    for dc in (-1, 0, 1):
                        y = x + dr + dc
                        if mark[y]:
                            continue
                        mark[y] = 1
                        if n == out.shape[0]:
                            bigger = np.empty(2 * n, dtype=np.int64)
                            bigger[:n] = out
                            out = bigger
                        out[n] = y
                        n += 1
    for i in range(n):
        mark[out[i]] = 0
    return out[:n]


@numba.njit(cache=True)
def _padded(blocked: BoolArray, penalty: F32Array) -> tuple[np.ndarray, np.ndarray, int]:
    h, w = blocked.shape
    w2 = w + 2
    blk = np.ones((h + 2) * w2, dtype=np.uint8)
    pen = np.zeros((h + 2) * w2, dtype=np.float32)
    for r in range(h):
        base = (r + 1) * w2 + 1
        for c in range(w):
            if not blocked[r, c]:
                blk[base + c] = 0
                pen[base + c] = penalty[r, c]
    return blk, pen, w2


@numba.njit(cache=True)
def _extract(
    blk: np.ndarray,
    pen: np.ndarray,
    g: F64Array,
    w2: int,
    w: int,
    start: int,
    goal: int,
    diagonal: float,
) -> tuple[I64Array, float]:
    """The path from start to goal moving always to the successor with the least step cost
    plus g (grid flat indices), and its cost; empty if it does not get there."""
    cap = 1024
    path = np.empty(cap, dtype=np.int64)
    n = 0
    s = start
    cost = 0.0
    limit = blk.shape[0]
    while True:
        if n == path.shape[0]:
            bigger = np.empty(2 * n, dtype=np.int64)
            bigger[:n] = path
            path = bigger
        path[n] = (s // w2 - 1) * w + (s % w2 - 1)
        n += 1
        if s == goal:
            return path[:n], cost
        if n > limit:
            return path[:0], _INF
        best, best_c, best_v = _INF, _INF, -1
        for k in range(8):
            c = _step_cost(blk, pen, s, k, w2, diagonal)
            if c < _INF:
                v = s + _offset(k, w2)
                if g[v] + c < best:
                    best, best_c, best_v = g[v] + c, c, v
        if best_v < 0 or best == _INF:
            return path[:0], _INF
        cost += best_c
        s = best_v


@dataclass
class DStarLite:
    """Incremental replanning (D* Lite) on a C-space that changes in windows.

    Attributes:
        budget: See `DEFAULT_BUDGET`.
        searches: Calls answered by the incremental search.
        restarts: Of those, the ones that started afresh (new goal, array or settings).
        fallbacks: Calls handed to `astar.plan` (goal blocked, or not connected to the start).
    """

    budget: int = DEFAULT_BUDGET
    searches: int = 0
    restarts: int = 0
    fallbacks: int = 0
    _key: tuple[object, ...] | None = None
    _arrays: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    _size: int = 0
    _w2: int = 0
    _start: int = -1
    _goal: int = -1
    _km: float = 0.0

    def reset(self) -> None:
        """Forget the search (the next call starts afresh)."""
        self._key = None
        self._arrays = {}

    def plan(
        self,
        space: CSpace,
        start_xy_m: tuple[float, float],
        goal_xy_m: tuple[float, float],
        cfg: PlannerConfig,
        changed: Sequence[CellWindow] | None,
    ) -> PlanResult:
        """Plan like `astar.plan`, reusing the previous search where the C-space did not change.

        Args:
            space: The C-space (the same array as the last call's, changed only in `changed`).
            start_xy_m: Start (x, y), m.
            goal_xy_m: Goal (x, y), m.
            cfg: Planner settings.
            changed: Windows (row0, col0, row1, col1) of `space` whose cells may have changed
                since the last call; None: anything may have (start afresh).

        Raises:
            As `astar.plan`.
        """
        if not all(math.isfinite(v) for v in (*start_xy_m, *goal_xy_m)):
            raise ValueError("start and goal must be finite")
        start_cell = world_to_grid(space, *start_xy_m)
        goal_cell = world_to_grid(space, *goal_xy_m)
        if not (in_bounds(space, *goal_cell) and in_bounds(space, *start_cell)):
            return self._fallback(space, start_xy_m, goal_xy_m, cfg)
        if space.blocked[goal_cell]:
            return self._fallback(space, start_xy_m, goal_xy_m, cfg)
        start, start_adjusted = astar.fix_start(space, start_cell, cfg)
        w = space.width
        key = (
            space.blocked.shape,
            space.origin_x_m,
            space.origin_y_m,
            space.cell_size_m,
            goal_cell,
            cfg.heuristic,
            cfg.step_costs,
        )
        w2 = w + 2
        s = (start[0] + 1) * w2 + start[1] + 1
        kind = HEURISTICS[cfg.heuristic]
        diagonal = 1.0 if cfg.step_costs == "uniform" else math.sqrt(2.0)
        if key != self._key or changed is None:
            self._restart(space, s, (goal_cell[0] + 1) * w2 + goal_cell[1] + 1, kind)
            self._key = key
            touched = np.empty(0, dtype=np.int64)
        else:
            a = self._arrays
            windows = np.array(changed, dtype=np.int64).reshape(-1, 4)
            margin = math.ceil(space.reach_m / space.cell_size_m) + 1
            windows += np.array([-margin, -margin, margin, margin])
            touched = _sync(
                a["blk"], a["pen"], space.blocked, space.penalty, windows, self._w2, a["mark"]
            )
            if s != self._start:
                self._km += _h(self._start, s, self._w2, kind)
                self._start = s
        status, settled = self._run(touched, kind, diagonal, self.budget)
        if status == _BUDGET:
            labels = space.labels
            if labels[start] != labels[goal_cell]:
                return self._fallback(space, start_xy_m, goal_xy_m, cfg)
            status, more = self._run(np.empty(0, dtype=np.int64), kind, diagonal, 1 << 62)
            settled += more
        if status != _DONE:
            return self._fallback(space, start_xy_m, goal_xy_m, cfg)
        a = self._arrays
        flat, cost = _extract(a["blk"], a["pen"], a["g"], w2, w, s, self._goal, diagonal)
        if len(flat) == 0:  # cannot happen after a finished search; kept as a guard
            return self._fallback(space, start_xy_m, goal_xy_m, cfg)
        self.searches += 1
        return finish_plan(
            space,
            cfg,
            flat,
            cost,
            settled,
            start,
            goal_cell,
            start_adjusted=start_adjusted,
            goal_adjusted=False,
            start_xy_m=start_xy_m,
            goal_xy_m=goal_xy_m,
        )

    def _fallback(
        self,
        space: CSpace,
        start_xy_m: tuple[float, float],
        goal_xy_m: tuple[float, float],
        cfg: PlannerConfig,
    ) -> PlanResult:
        self.fallbacks += 1
        return astar.plan(space, start_xy_m, goal_xy_m, cfg)

    def _restart(self, space: CSpace, start: int, goal: int, kind: int) -> None:
        self.restarts += 1
        blk, pen, w2 = _padded(space.blocked, space.penalty)
        n2 = blk.shape[0]
        g = np.full(n2, np.inf)
        rhs = np.full(n2, np.inf)
        cap = 1 << 16
        self._arrays = {
            "blk": blk,
            "pen": pen,
            "g": g,
            "rhs": rhs,
            "stamp": np.zeros(n2, dtype=np.uint32),
            "mark": np.zeros(n2, dtype=np.uint8),
            "hk1": np.empty(cap),
            "hk2": np.empty(cap),
            "hid": np.empty(cap, dtype=np.int64),
        }
        self._w2, self._start, self._goal, self._km = w2, start, goal, 0.0
        rhs[goal] = 0.0
        a = self._arrays
        self._size = _queue(
            a["hk1"], a["hk2"], a["hid"], 0, a["stamp"], g, rhs, goal, start, w2, kind, 0.0
        )

    def _run(self, touched: I64Array, kind: int, diagonal: float, budget: int) -> tuple[int, int]:
        a = self._arrays
        status, size, settled, hk1, hk2, hid = _search(
            a["blk"],
            a["pen"],
            a["g"],
            a["rhs"],
            a["stamp"],
            a["hk1"],
            a["hk2"],
            a["hid"],
            self._size,
            self._w2,
            self._start,
            self._goal,
            self._km,
            kind,
            diagonal,
            budget,
            touched,
        )
        a["hk1"], a["hk2"], a["hid"] = hk1, hk2, hid
        self._size = size
        return int(status), int(settled)
