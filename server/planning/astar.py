"""8-connected grid A* on a `CSpace`, with true step costs and a keep-away cost near walls.

Hart, Nilsson & Raphael, "A Formal Basis for the Heuristic Determination of Minimum Cost Paths"
(1968). A step costs its length (1 straight, sqrt(2) diagonal, in cells) times
``1 + penalty[entered cell]``; diagonal steps may not cut a blocked corner. The heuristics
(octile, Euclidean, Chebyshev) are all admissible and consistent for these costs, so the path is
optimal. The open list is ordered by ``g + h (1 + 1e-9)`` (ties towards the goal) quantised to
2^-20 cells; keys that close may pop in either order, which could add at most about 1e-6 cells
per step of the path (the tests find the costs equal to an independent Dijkstra's to 1e-6
relative; the bench's costs equal the plain-Python A*'s to the printed 1e-3). With
`step_costs="uniform"` (the seed's preset) every move costs 1 instead, with the Chebyshev
heuristic.

Before any search: a start inside an obstacle moves to the nearest free cell (the seed's BFS
fix, done as a nearest-cell search in a window); a goal that is blocked or not connected to the
start moves to the nearest connected free cell within `goal_search_radius_m`; if there is none
the answer is `NoPathFound` at once, from the C-space's connected components. The inner loop is
compiled with numba (see `_search`); without a keep-away cost the search is jump point search
(`server.planning.jps`), same optimal costs.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

from server.planning import jps
from server.planning.config import Heuristic, PlannerConfig
from server.planning.cspace import BoolArray, CSpace, F32Array
from server.planning.frames import Cell, cells_to_world, in_bounds, world_to_grid
from server.planning.jps import (
    doubled,
    heap_pop,
    heap_push,
    index_bits,
    key_scale,
    pad_index,
    padded_info,
    unpad_index,
)

I64Array = npt.NDArray[np.int64]

HEURISTICS: dict[Heuristic, int] = {"octile": 0, "euclidean": 1, "chebyshev": 2}
_SQRT2 = math.sqrt(2.0)
_TIE_BREAK = 1e-9


class PlanningError(Exception):
    """Base of the planner's typed failures (like Nav2's planner_exceptions)."""


class StartOutsideMap(PlanningError):  # noqa: N818 (Nav2's names)
    """The start lies outside the map."""


class GoalOutsideMap(PlanningError):  # noqa: N818 (Nav2's names)
    """The goal lies outside the map."""


class StartOccupied(PlanningError):  # noqa: N818 (Nav2's names)
    """The start is inside an obstacle with no free cell within the search radius."""


class GoalOccupied(PlanningError):  # noqa: N818 (Nav2's names)
    """The goal is inside an obstacle with no reachable free cell within the search radius."""


class NoPathFound(PlanningError):  # noqa: N818 (Nav2's names)
    """Start and goal are not connected in the C-space."""


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A planned path.

    Attributes:
        cells: (N, 2) int64 (row, col) of the full 8-connected cell path, start to goal.
        waypoint_cells: (M, 2) int64 cells kept after line-of-sight simplification (all of
            `cells` when simplification is off).
        waypoints_xy_m: (M, 2) world (x, y), m: the exact start and goal points (unless adjusted)
            with the cell centres of the waypoints in between.
        length_m: Length of the waypoint polyline, m.
        cost: A* cost of `cells`, in cells (length plus keep-away cost).
        start_cell: Cell the search started from (after any start fix).
        goal_cell: Cell the search ended at (after any goal adjustment).
        start_adjusted: True if the start was inside an obstacle and moved.
        goal_adjusted: True if the goal was blocked or unreachable and moved.
        expansions: Cells expanded by the search (jump points, for jump point search).
        occupied_threshold: Log-odds threshold of the C-space planned on.
    """

    cells: I64Array
    waypoint_cells: I64Array
    waypoints_xy_m: npt.NDArray[np.float64]
    length_m: float
    cost: float
    start_cell: Cell
    goal_cell: Cell
    start_adjusted: bool
    goal_adjusted: bool
    expansions: int
    occupied_threshold: int


@numba.njit(cache=True)
def cell_heuristic(dr: int, dc: int, kind: int) -> float:
    """Distance estimate in cells for row and column offsets dr, dc >= 0.

    Kinds as in `HEURISTICS`: 0 octile, 1 Euclidean, 2 Chebyshev.
    """
    if kind == 0:
        return dr + dc + (1.4142135623730951 - 2.0) * min(dr, dc)
    if kind == 1:
        return math.sqrt(dr * dr + dc * dc)
    return float(max(dr, dc))


@numba.njit(cache=True)
def _search(
    blocked: BoolArray,
    penalty: F32Array,
    start: int,
    goal: int,
    kind: int,
    tie: float,
    max_penalty: float,
    diagonal: float,
    ball_weight: float = 0.0,
    ball_radius: float = 0.0,
    max_expansions: int = -1,
) -> tuple[I64Array, float, int]:
    """A* over flat cell indices; returns (path of flat indices, cost, expansions).

    With `max_expansions` >= 0 the search gives up (no path) after that many expansions.

    A diagonal step costs `diagonal` (sqrt(2): true lengths; 1: the seed's uniform costs).
    The heuristic is ``h + ball_weight * min(ball_radius, h)``: with every cell nearer the goal
    than `ball_radius` (cells) costing at least `ball_weight` extra per cell of step (a goal deep
    in unknown space, `goal_ball`), the last `ball_radius` of any path costs that much more, and
    the heuristic stays consistent (0, 0: the plain one).

    Works on a copy of the grid padded by one blocked cell (no bounds checks), keeps one status
    byte per cell (blocked, closed, seen, parent direction), and orders the open list by
    ``g + h (1 + tie)`` quantised to 2^-20 cells and packed with the cell index into one int64
    (binary heap in an array, lazy deletion). Successors whose key is no larger than the node
    just expanded's (the usual case when heading towards the goal) go on a LIFO stack instead of
    the heap; they are no worse than anything in the heap, so the order stays best-first.
    """
    w = blocked.shape[1]
    # per padded cell: bit 0 blocked, bit 1 closed, bit 2 seen, bits 4-7 parent direction
    info, w2 = padded_info(blocked)
    n2 = info.shape[0]
    use_pen = max_penalty > 0.0
    g = np.empty(n2, dtype=np.float64)
    s = pad_index(start, w, w2)
    t = pad_index(goal, w, w2)
    gr = t // w2
    gc = t - gr * w2
    off = np.array([-w2, w2, -1, 1, -w2 - 1, -w2 + 1, w2 - 1, w2 + 1])
    dr8 = np.array([-1, 1, 0, 0, -1, -1, 1, 1])
    dc8 = np.array([0, 0, -1, 1, -1, 1, -1, 1])
    step8 = np.array([1.0, 1.0, 1.0, 1.0, diagonal, diagonal, diagonal, diagonal])
    idx_bits = index_bits(n2)
    scale = key_scale(n2, idx_bits, max_penalty)
    mask = (np.int64(1) << idx_bits) - 1
    hw = 1.0 + tie
    heap = np.empty(1 << 15, dtype=np.int64)
    g[s] = 0.0
    info[s] |= 4
    sr = s // w2
    sc = s - sr * w2
    h0 = cell_heuristic(abs(sr - gr), abs(sc - gc), kind)
    h0 += ball_weight * min(ball_radius, h0)
    heap[0] = (np.int64(h0 * hw * scale) << idx_bits) | s
    size = 1
    expansions = 0
    found = False
    stack = np.empty(1 << 12, dtype=np.int64)
    ssize = 0
    while True:
        if ssize > 0:
            ssize -= 1
            top = stack[ssize]
        elif size > 0:
            top = heap_pop(heap, size)
            size -= 1
        else:
            break
        u = top & mask
        iu = info[u]
        if iu & 2:
            continue
        info[u] = iu | 2
        expansions += 1
        if u == t:
            found = True
            break
        if expansions == max_expansions:
            break
        ur = u // w2
        uc = u - ur * w2
        gu = g[u]
        free_n = (info[u - w2] & 1) == 0
        free_s = (info[u + w2] & 1) == 0
        free_w = (info[u - 1] & 1) == 0
        free_e = (info[u + 1] & 1) == 0
        for k in range(8):
            if k == 0:
                ok = free_n
            elif k == 1:
                ok = free_s
            elif k == 2:
                ok = free_w
            elif k == 3:
                ok = free_e
            elif k == 4:
                ok = free_n and free_w
            elif k == 5:
                ok = free_n and free_e
            elif k == 6:
                ok = free_s and free_w
            else:
                ok = free_s and free_e
            if not ok:
                continue
            v = u + off[k]
            iv = info[v]
            if iv & 3:
                continue
            vr = ur + dr8[k]
            vc = uc + dc8[k]
            pen = penalty[vr - 1, vc - 1] if use_pen else 0.0
            gv = gu + step8[k] * (1.0 + pen)
            if (iv & 4) and gv >= g[v]:
                continue
            g[v] = gv
            info[v] = (iv & 15) | 4 | (k << 4)
            hv = cell_heuristic(abs(vr - gr), abs(vc - gc), kind)
            hv += ball_weight * min(ball_radius, hv)
            key = (np.int64((gv + hv * hw) * scale) << idx_bits) | v
            if (key >> idx_bits) <= (top >> idx_bits):
                # no worse than the node just expanded, hence than the whole heap: LIFO
                if ssize == stack.shape[0]:
                    stack = doubled(stack)
                stack[ssize] = key
                ssize += 1
                continue
            if size == heap.shape[0]:
                heap = doubled(heap)
            heap_push(heap, size, key)
            size += 1
    if not found:
        return np.empty(0, dtype=np.int64), np.inf, expansions
    count = 1
    x = t
    while x != s:
        x -= off[info[x] >> 4]
        count += 1
    path = np.empty(count, dtype=np.int64)
    x = t
    for i in range(count - 1, -1, -1):
        path[i] = unpad_index(x, w, w2)
        if i > 0:
            x -= off[info[x] >> 4]
    return path, g[t], expansions


@numba.njit(cache=True)
def goal_ball(
    blocked: BoolArray, penalty: F32Array, goal_r: int, goal_c: int, weight: float
) -> float:
    """Euclidean distance, cells, from the goal cell to the nearest cell that is free and
    costs less than `weight` extra (0: the goal cell is one): every cell nearer than this costs
    at least `weight` extra or is blocked. Searched in square rings outwards (O(r²) cells; past
    64 rings, from the first ring that can reach the box of all such cells); off the grid
    counts as blocked."""
    h, w = blocked.shape
    best2 = -1
    k = 0
    while best2 < 0 or k * k < best2:
        if k > h + w:
            break
        if k == 64 and best2 < 0:
            # far from any such cell (a goal deep in unknown space): skip the rings that
            # cannot reach the box holding them all (one pass over the grid)
            r0, r1, c0, c1 = h, -1, w, -1
            for r in range(h):
                for c in range(w):
                    if not blocked[r, c] and penalty[r, c] < weight:
                        r0, r1 = min(r0, r), max(r1, r)
                        c0, c1 = min(c0, c), max(c1, c)
            if r1 < 0:
                break
            dr = max(r0 - goal_r, goal_r - r1, 0)
            dc = max(c0 - goal_c, goal_c - c1, 0)
            k = max(k, dr, dc)
        for r in range(goal_r - k, goal_r + k + 1):
            if r < 0 or r >= h:
                continue
            edge = r == goal_r - k or r == goal_r + k
            step = 1 if edge else 2 * k
            c = goal_c - k
            while c <= goal_c + k:
                if 0 <= c < w and not blocked[r, c] and penalty[r, c] < weight:
                    d2 = (r - goal_r) ** 2 + (c - goal_c) ** 2
                    if best2 < 0 or d2 < best2:
                        best2 = d2
                c += step if step > 0 else 1
        k += 1
    if best2 < 0:
        return float(h + w)
    return math.sqrt(best2)


@numba.njit(cache=True)
def _line_ok(
    blocked: BoolArray, penalty: F32Array, limit: float, r0: int, c0: int, r1: int, c1: int
) -> bool:
    """Supercover line check: no blocked cell and no penalty above `limit` on the segment."""
    nr = abs(r1 - r0)
    nc = abs(c1 - c0)
    sr = 1 if r1 > r0 else -1
    sc = 1 if c1 > c0 else -1
    r = r0
    c = c0
    ir = 0
    ic = 0
    if blocked[r, c] or penalty[r, c] > limit:
        return False
    while ir < nr or ic < nc:
        decision = (1 + 2 * ic) * nr - (1 + 2 * ir) * nc
        if decision == 0:
            # through a corner: both side cells count as touched (for collision only; the
            # keep-away limit applies to the cells the segment runs through)
            if blocked[r + sr, c] or blocked[r, c + sc]:
                return False
            r += sr
            c += sc
            ir += 1
            ic += 1
        elif decision < 0:
            c += sc
            ic += 1
        else:
            r += sr
            ir += 1
        if blocked[r, c] or penalty[r, c] > limit:
            return False
    return True


@numba.njit(cache=True)
def _line_meets(mask: BoolArray, r0: int, c0: int, r1: int, c1: int) -> bool:
    """True if the supercover segment runs through a `mask` cell after its first cell."""
    nr = abs(r1 - r0)
    nc = abs(c1 - c0)
    sr = 1 if r1 > r0 else -1
    sc = 1 if c1 > c0 else -1
    r = r0
    c = c0
    ir = 0
    ic = 0
    while ir < nr or ic < nc:
        decision = (1 + 2 * ic) * nr - (1 + 2 * ir) * nc
        if decision == 0:
            r += sr
            c += sc
            ir += 1
            ic += 1
        elif decision < 0:
            c += sc
            ic += 1
        else:
            r += sr
            ir += 1
        if mask[r, c]:
            return True
    return False


@numba.njit(cache=True)
def _simplify(
    blocked: BoolArray,
    penalty: F32Array,
    rows: I64Array,
    cols: I64Array,
    unknown: BoolArray,
    unknown_costs: bool,
) -> I64Array:
    """Greedy line-of-sight shortcuts; returns the indices of the kept path points.

    With `unknown_costs` (unknown cells cost extra), a shortcut runs through unknown cells only
    where the path it replaces does after its anchor: the path's way into the unknown (at the
    frontier it chose) is kept."""
    n = rows.shape[0]
    keep = np.empty(n, dtype=np.int64)
    m = 0
    keep[m] = 0
    m += 1
    anchor = 0
    while anchor < n - 1:
        limit = penalty[rows[anchor], cols[anchor]]
        best = anchor + 1
        j = anchor + 1
        all_unknown = True
        while j < n:
            limit = max(limit, penalty[rows[j], cols[j]])
            all_unknown = all_unknown and unknown[rows[j], cols[j]]
            entering = unknown_costs and not all_unknown
            if entering and _line_meets(unknown, rows[anchor], cols[anchor], rows[j], cols[j]):
                break
            if _line_ok(
                blocked, penalty, limit + 1e-6, rows[anchor], cols[anchor], rows[j], cols[j]
            ):
                best = j
                j += 1
            else:
                break
        keep[m] = best
        m += 1
        anchor = best
    return keep[:m]


def line_of_sight(space: CSpace, a: Cell, b: Cell, *, max_penalty: float = np.inf) -> bool:
    """True if the straight segment between two cell centres touches no blocked cell.

    Uses a supercover traversal (every cell the segment passes through, both side cells where it
    crosses a corner exactly).

    Args:
        space: The C-space.
        a: (row, col) of one end.
        b: (row, col) of the other end.
        max_penalty: Also fail on cells whose keep-away penalty exceeds this.
    """
    if not (in_bounds(space, *a) and in_bounds(space, *b)):
        return False
    return bool(_line_ok(space.blocked, space.penalty, float(max_penalty), a[0], a[1], b[0], b[1]))


def path_is_clear(space: CSpace, cells: I64Array, *, outside_free: bool = False) -> bool:
    """True if every segment of a cell polyline has line of sight in `space` (and is on it).

    Args:
        space: The C-space.
        cells: (N, 2) (row, col) of the polyline's points.
        outside_free: Cells off the grid are free (unknown space beyond the map, planned
            through optimistically): only the parts of the segments on the grid are checked.
    """
    pts = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(pts) == 0:
        return True
    if outside_free:
        return _clipped_path_clear(space, pts)
    for i in range(len(pts)):
        if not in_bounds(space, int(pts[i, 0]), int(pts[i, 1])):
            return False
    if len(pts) == 1:
        return not bool(space.blocked[pts[0, 0], pts[0, 1]])
    return all(
        line_of_sight(space, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])))
        for p, q in itertools.pairwise(pts)
    )


def _clipped_path_clear(space: CSpace, pts: I64Array) -> bool:
    """`path_is_clear` for the parts of the segments that lie on the grid."""
    if len(pts) == 1:
        r, c = int(pts[0, 0]), int(pts[0, 1])
        return not in_bounds(space, r, c) or not bool(space.blocked[r, c])
    for p, q in itertools.pairwise(pts):
        clipped = clip_segment(
            (float(p[0]), float(p[1])), (float(q[0]), float(q[1])), space.height, space.width
        )
        if clipped is None:
            continue
        a, b = clipped
        if not line_of_sight(space, a, b):
            return False
    return True


def clip_segment(
    a: tuple[float, float], b: tuple[float, float], rows: int, cols: int
) -> tuple[Cell, Cell] | None:
    """The part of the segment a-b (cell coordinates, (row, col)) on a rows x cols grid, as
    its two end cells (Liang-Barsky), or None if it misses the grid."""
    lo, hi = 0.0, 1.0
    d = (b[0] - a[0], b[1] - a[1])
    for k, size in ((0, rows), (1, cols)):
        for p, q in ((-d[k], a[k]), (d[k], size - 1 - a[k])):
            if p == 0.0:
                if q < 0.0:
                    return None
                continue
            s = q / p
            if p < 0.0:
                lo = max(lo, s)
            else:
                hi = min(hi, s)
    if lo > hi:
        return None

    def at(s: float) -> Cell:
        r = min(max(round(a[0] + s * d[0]), 0), rows - 1)
        c = min(max(round(a[1] + s * d[1]), 0), cols - 1)
        return int(r), int(c)

    return at(lo), at(hi)


def nearest_free_cell(
    space: CSpace, cell: Cell, radius_cells: float, *, label: int | None = None
) -> Cell | None:
    """The free cell nearest (Euclidean) to `cell` within `radius_cells`, or None.

    Args:
        space: The C-space.
        cell: (row, col) to search around; it may lie outside the grid.
        radius_cells: Search radius, cells.
        label: If given, only cells of this connected component count.
    """
    k = math.floor(radius_cells)
    r0, c0 = cell
    lo_r, hi_r = max(r0 - k, 0), min(r0 + k + 1, space.height)
    lo_c, hi_c = max(c0 - k, 0), min(c0 + k + 1, space.width)
    if lo_r >= hi_r or lo_c >= hi_c:
        return None
    rr, cc = np.mgrid[lo_r:hi_r, lo_c:hi_c]
    ok = ~space.blocked[lo_r:hi_r, lo_c:hi_c]
    if label is not None:
        ok &= space.labels[lo_r:hi_r, lo_c:hi_c] == label
    sq = (rr - r0) ** 2 + (cc - c0) ** 2
    ok &= sq <= radius_cells**2 + 1e-9
    if not ok.any():
        return None
    sq = np.where(ok, sq, np.iinfo(np.int64).max)
    i = int(np.argmin(sq))
    return int(rr.flat[i]), int(cc.flat[i])


def fix_start(space: CSpace, cell: Cell, cfg: PlannerConfig) -> tuple[Cell, bool]:
    """The start cell, or the nearest free cell within `cfg.start_search_radius_m` if it is
    blocked (StartOccupied if none); and whether it moved."""
    if not space.blocked[cell]:
        return cell, False
    fixed = nearest_free_cell(space, cell, cfg.start_search_radius_m / space.cell_size_m)
    if fixed is None:
        raise StartOccupied(
            f"start cell {cell} is inside an obstacle with no free cell within "
            f"{cfg.start_search_radius_m:.2f} m"
        )
    return fixed, True


def _fix_goal(space: CSpace, cell: Cell, label: int, cfg: PlannerConfig) -> tuple[Cell, bool]:
    if not space.blocked[cell] and space.labels[cell] == label:
        return cell, False
    fixed = nearest_free_cell(
        space, cell, cfg.goal_search_radius_m / space.cell_size_m, label=label
    )
    if fixed is not None:
        return fixed, True
    if space.blocked[cell]:
        what = "unknown space" if space.unknown[cell] else "an obstacle"
        raise GoalOccupied(
            f"goal cell {cell} is inside {what} with no reachable free cell within "
            f"{cfg.goal_search_radius_m:.2f} m"
        )
    raise NoPathFound(f"goal cell {cell} is not connected to start (separate free regions)")


COMPONENTS_AFTER_EXPANSIONS = 200_000
"""`plan` on a C-space whose connected components are not computed yet (each map update resets
them; labelling a 2000 x 2000 array takes about 17 ms) searches at once, and computes them only
if this many expansions did not reach a free goal: then whether the goal is reachable at all,
and the nearest reachable cell to move it to, come from the components as before."""


def _astar(
    space: CSpace, start: Cell, goal: Cell, cfg: PlannerConfig, max_expansions: int
) -> tuple[I64Array, float, int]:
    """`_search` between two free cells with `cfg`'s costs and heuristic."""
    w = space.width
    uniform = cfg.step_costs == "uniform"
    ball_w, ball_r = 0.0, 0.0
    unknown_w = cfg.unknown_weight if cfg.unknown_as_free else 0.0
    if unknown_w > 0.0 and cfg.unknown_heuristic and cfg.heuristic == "octile" and not uniform:
        ball_w = unknown_w * (1.0 - 1e-6)  # below float32 round-off of the penalties
        key = (goal[0], goal[1], ball_w)
        ball_r = space.ball_cache.get(key, -1.0)
        if ball_r < 0.0:
            ball_r = goal_ball(space.blocked, space.penalty, goal[0], goal[1], ball_w)
            space.ball_cache[key] = ball_r
    flat, cost, expansions = _search(
        space.blocked,
        space.penalty,
        start[0] * w + start[1],
        goal[0] * w + goal[1],
        HEURISTICS[cfg.heuristic],
        _TIE_BREAK,
        space.max_penalty,
        1.0 if uniform else _SQRT2,
        ball_w,
        ball_r,
        max_expansions,
    )
    return flat, float(cost), int(expansions)


def plan(
    space: CSpace,
    start_xy_m: tuple[float, float],
    goal_xy_m: tuple[float, float],
    cfg: PlannerConfig,
) -> PlanResult:
    """Plan a path between two world points on a C-space.

    Args:
        space: The C-space (`compute_cspace`).
        start_xy_m: Start (x, y), m, map frame.
        goal_xy_m: Goal (x, y), m, map frame.
        cfg: Planner settings (heuristic, simplification, search radii).

    Returns:
        The path.

    Raises:
        StartOutsideMap, GoalOutsideMap, StartOccupied, GoalOccupied, NoPathFound.
    """
    if not all(math.isfinite(v) for v in (*start_xy_m, *goal_xy_m)):
        raise ValueError("start and goal must be finite")
    start_cell = world_to_grid(space, *start_xy_m)
    goal_cell = world_to_grid(space, *goal_xy_m)
    if not in_bounds(space, *goal_cell):
        x1 = space.origin_x_m + space.width * space.cell_size_m
        y1 = space.origin_y_m + space.height * space.cell_size_m
        raise GoalOutsideMap(
            f"goal ({goal_xy_m[0]:.2f}, {goal_xy_m[1]:.2f}) m is outside the map "
            f"(x {space.origin_x_m:.2f}..{x1:.2f} m, y {space.origin_y_m:.2f}..{y1:.2f} m)"
        )
    if not in_bounds(space, *start_cell):
        raise StartOutsideMap(f"start {start_xy_m} m is outside the map")
    start, start_adjusted = fix_start(space, start_cell, cfg)
    w = space.width
    uniform = cfg.step_costs == "uniform"
    jump = cfg.jump_points and space.max_penalty == 0.0 and not uniform
    found = None
    if not jump and not space.labels_ready and not space.blocked[goal_cell]:
        # a map update reset the components (a full labelling of the array): search first,
        # and label only if the search does not get there soon (the goal may be unreachable)
        found = _astar(space, start, goal_cell, cfg, COMPONENTS_AFTER_EXPANSIONS)
        goal, goal_adjusted = goal_cell, False
    if found is None or len(found[0]) == 0:
        tried = 0 if found is None else found[2]
        goal, goal_adjusted = _fix_goal(space, goal_cell, int(space.labels[start]), cfg)
        s, t = start[0] * w + start[1], goal[0] * w + goal[1]
        found = (
            jps.search(space.blocked, s, t, _TIE_BREAK)
            if jump
            else _astar(space, start, goal, cfg, -1)
        )
        found = (found[0], found[1], found[2] + tried)
    flat, cost, expansions = found
    if len(flat) == 0:  # cannot happen when labels are right; kept as a guard
        raise NoPathFound(f"no path from {start} to {goal}")
    return finish_plan(
        space,
        cfg,
        flat,
        float(cost),
        int(expansions),
        start,
        goal,
        start_adjusted=start_adjusted,
        goal_adjusted=goal_adjusted,
        start_xy_m=start_xy_m,
        goal_xy_m=goal_xy_m,
    )


def finish_plan(
    space: CSpace,
    cfg: PlannerConfig,
    flat: I64Array,
    cost: float,
    expansions: int,
    start: Cell,
    goal: Cell,
    *,
    start_adjusted: bool,
    goal_adjusted: bool,
    start_xy_m: tuple[float, float],
    goal_xy_m: tuple[float, float],
) -> PlanResult:
    """The `PlanResult` of a searched cell path (flat indices row * width + col, start to
    goal): simplified (`cfg.simplify`), with the exact start and goal points unless moved."""
    w = space.width
    cells = np.stack([flat // w, flat % w], axis=1)
    if cfg.simplify and len(cells) > 2:
        keep = _simplify(
            space.blocked,
            space.penalty,
            np.ascontiguousarray(cells[:, 0]),
            cells[:, 1].copy(),
            space.unknown,
            cfg.unknown_as_free and cfg.unknown_weight > 0.0,
        )
        waypoint_cells = cells[keep]
    else:
        waypoint_cells = cells
    if len(waypoint_cells) == 1:  # start and goal in one cell: still a start and an end point
        waypoint_cells = np.vstack([waypoint_cells, waypoint_cells])
    xy = cells_to_world(space, waypoint_cells)
    if not start_adjusted:
        xy[0] = start_xy_m
    if not goal_adjusted:
        xy[-1] = goal_xy_m
    length = float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
    return PlanResult(
        cells=cells,
        waypoint_cells=waypoint_cells,
        waypoints_xy_m=xy,
        length_m=length,
        cost=float(cost),
        start_cell=start,
        goal_cell=goal,
        start_adjusted=start_adjusted,
        goal_adjusted=goal_adjusted,
        expansions=int(expansions),
        occupied_threshold=space.occupied_threshold,
    )
