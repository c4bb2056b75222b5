"""Corner rounding of a planned path: each corner cut short where the cut stays in free space.

A grid path, even after line-of-sight shortcuts, turns at its corners within a few centimetres
(a 90° maze corner comes out as two or three 45° vertices 2-4 cm apart), and a follower has to
crawl around such a corner. Here every vertex that turns more than `min_turn_rad` is replaced
by two points `cut_m` before and after it on its two segments (at most half of a segment
between two vertices, most of the first and last one), if the straight cut between them
touches no blocked cell of the C-space; that is repeated `iterations` times with half the cut
each time (Chaikin-like corner cutting, local and checked). A corner whose cut would hit a wall,
or cross unknown cells where the corner itself is known (the path's way into the unknown is
kept, as `astar`'s shortcuts keep it), stays as it was. The ends never move.

Each cut is checked with the pieces of the two segments it leaves, and the whole result once
more at the end (as `path_is_clear` sees it: cells of the points). The cut runs through cells
nearer the walls than the corner's cells (the keep-away cost is not
consulted), never through blocked ones: the path stays in the C-space (walls grown by the
inflation radius). Pure: arrays in and out.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from server.planning.astar import _line_meets, line_of_sight, path_is_clear
from server.planning.cspace import CSpace
from server.planning.frames import in_bounds, world_to_cells, world_to_grid

F64Array = npt.NDArray[np.float64]


def round_corners(
    space: CSpace,
    xy: F64Array,
    *,
    cut_m: float = 0.15,
    iterations: int = 3,
    min_turn_rad: float = math.radians(20.0),
    outside_free: bool = True,
) -> F64Array:
    """The polyline with its corners cut (see the module docstring).

    Args:
        space: The C-space the path was planned on.
        xy: (N, 2) path points (x, y), m, map frame.
        cut_m: How far before and after a corner the first cut starts, m (0: no rounding).
        iterations: Cuts, each with half the previous length.
        min_turn_rad: Corners that turn less than this are kept as they are, rad.
        outside_free: Parts of the path off the grid are free (unknown space beyond the map).

    Returns:
        (M, 2) points, M >= N unless nothing was cut (then `xy` itself); the first and last
        points are `xy`'s. If the result were not clear in `space` (`path_is_clear`), `xy`.
    """
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if cut_m <= 0.0 or len(pts) < 3:
        return pts
    d = cut_m
    out = pts
    for _ in range(iterations):
        out = _cut_once(space, out, d, min_turn_rad)
        d /= 2.0
    if len(out) == len(pts):
        return pts
    if not path_is_clear(space, world_to_cells(space, out), outside_free=outside_free):
        return pts
    return out


def _cut_once(space: CSpace, pts: F64Array, d: float, min_turn_rad: float) -> F64Array:
    out = [pts[0]]
    last = len(pts) - 1
    for k in range(1, last):
        a, b, c = out[-1], pts[k], pts[k + 1]
        ab, bc = b - a, c - b
        la, lc = float(np.hypot(*ab)), float(np.hypot(*bc))
        if la < 1e-9:
            continue  # b coincides with the point before it
        if lc < 1e-9:
            out.append(b)
            continue
        turn = abs(math.remainder(math.atan2(bc[1], bc[0]) - math.atan2(ab[1], ab[0]), math.tau))
        if turn < min_turn_rad:
            out.append(b)
            continue
        # the segment before is shared with the previous corner's cut (half each) unless it
        # starts the path; the same for the segment after
        da = min(d, 0.9 * la if k == 1 else 0.5 * la)
        dc = min(d, 0.9 * lc if k + 1 == last else 0.5 * lc)
        p = b - ab * (da / la)
        q = b + bc * (dc / lc)
        # the cut, and the pieces of the segments it leaves (cells round differently)
        ok = _cut_clear(space, b, p, q) and _clear(space, a, p)
        if ok and k + 1 == last:
            ok = _clear(space, q, c)
        if ok:
            out += [p, q]
        else:
            out.append(b)
    out.append(pts[-1])
    return np.array(out)


def _clear(space: CSpace, p: F64Array, q: F64Array) -> bool:
    """The segment p-q touches no blocked cell (parts off the grid count as free)."""
    return path_is_clear(space, world_to_cells(space, np.array([p, q])), outside_free=True)


def _cut_clear(space: CSpace, b: F64Array, p: F64Array, q: F64Array) -> bool:
    """The cut p-q touches no blocked cell and, where corner b is known, no unknown cell."""
    rp, rq, rb = (world_to_grid(space, *v) for v in (p, q, b))
    if not (in_bounds(space, *rp) and in_bounds(space, *rq)):
        return False  # off the grid (beyond the map): left as planned
    if not line_of_sight(space, rp, rq):
        return False
    corner_unknown = in_bounds(space, *rb) and bool(space.unknown[rb])
    if corner_unknown:
        return True
    return not (bool(space.unknown[rp]) or _line_meets(space.unknown, rp[0], rp[1], rq[0], rq[1]))
