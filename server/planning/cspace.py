"""Configuration space: the SLAM map's walls grown by a disc, with a keep-away cost near walls.

Two ways to grow the walls give the same mask:

* `inflate_convolve`: the seed's way, a 2-D convolution with a circular filter
  (``scipy.signal.convolve2d(mode="same")``), O(N r^2); kept as the reference and the bench
  baseline.
* `inflate_distance`: an exact squared Euclidean distance transform (Felzenszwalb &
  Huttenlocher, "Distance Transforms of Sampled Functions", 2012) compiled with numba, O(N),
  thresholded at the radius. The same transform gives every cell's clearance, from which the
  keep-away cost follows. This is the one `compute_cspace` uses.

Reachability is given by connected components (`scipy.ndimage.label`, computed when first
asked for), so a planner can answer "no path" at once. Diagonal steps may not cut corners (both
side cells must be free), so 8-connected reachability equals 4-connected components.

A growing map changes in tiles: `update_cspace` recomputes only the windows around the changed
cells (a wall affects cells within the inflation and keep-away distances), `grow_cspace` puts a
C-space into a larger array of the same frame, `pad_cspace` extends one by unknown cells (goals
beyond the map), `coarsen_cspace` merges its cells for a search over a large area.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numba
import numpy as np
import numpy.typing as npt
from scipy import ndimage

from botlab.types import OccupancyGrid
from server.planning.config import PlannerConfig

BoolArray = npt.NDArray[np.bool_]
F32Array = npt.NDArray[np.float32]
F64Array = npt.NDArray[np.float64]
I32Array = npt.NDArray[np.int32]

_EPS = 1e-9


@dataclass(frozen=True, eq=False)
class CSpace:
    """The planner's view of one map.

    Attributes:
        blocked: (H, W) bool, True where the robot's centre may not be.
        penalty: (H, W) float32 >= 0, keep-away cost of entering a cell, as a multiple of the
            step's length (0 far from walls and on blocked cells).
        clearance_m: (H, W) float32, distance from the cell centre to the nearest wall cell
            centre, m (capped at a large value when the map has no walls). Exact up to
            `reach_m`; after `update_cspace` a value beyond `reach_m` may be smaller than the
            true distance (it is still beyond `reach_m`).
        unknown: (H, W) bool, cells whose log-odds lies in the unknown band.
        origin_x_m: World x of cell (0, 0)'s corner, m.
        origin_y_m: World y of cell (0, 0)'s corner, m.
        cell_size_m: Cell side, m.
        occupied_threshold: The log-odds threshold these walls were drawn at.
        max_penalty: Largest keep-away penalty (0: uniform step costs); after an incremental
            update, an upper bound of it.
        reach_m: How far a wall's influence reaches (inflation or keep-away distance), m.
    """

    blocked: BoolArray
    penalty: F32Array
    clearance_m: F32Array
    unknown: BoolArray
    origin_x_m: float
    origin_y_m: float
    cell_size_m: float
    occupied_threshold: int
    max_penalty: float = 0.0
    reach_m: float = 0.0
    _labels: list[I32Array] = field(default_factory=list, repr=False)
    _balls: dict[tuple[int, int, float], float] = field(default_factory=dict, repr=False)

    @property
    def ball_cache(self) -> dict[tuple[int, int, float], float]:
        """Goal-ball radii found on this C-space (`astar.goal_ball`), by (goal row, goal col,
        weight), cells. `update_cspace` carries them over, shrunk to the changed cells that
        come nearer: a radius kept is then at most the true one (the heuristic built on it
        stays consistent), never recomputed from scratch on a map update."""
        return self._balls

    @property
    def width(self) -> int:
        return int(self.blocked.shape[1])

    @property
    def height(self) -> int:
        return int(self.blocked.shape[0])

    @property
    def labels_ready(self) -> bool:
        """The connected components are computed already (`labels` costs nothing)."""
        return bool(self._labels)

    @property
    def labels(self) -> I32Array:
        """(H, W) int32 connected components of the free cells (4-connected), 0 on blocked
        cells; two free cells are connected iff their labels are equal (computed once)."""
        if not self._labels:
            labels, _ = ndimage.label(~self.blocked)
            self._labels.append(labels.astype(np.int32, copy=False))
        return self._labels[0]


def wall_mask(cells: npt.NDArray[np.int8], occupied_threshold: int) -> BoolArray:
    """(H, W) bool: cells whose log-odds is strictly above `occupied_threshold`."""
    return np.asarray(cells, dtype=np.int8) > np.int8(occupied_threshold)


def disc_kernel(radius_cells: float) -> F64Array:
    """The circular filter: 1 where the offset's length is <= radius_cells, shape (2k+1, 2k+1)."""
    k = int(np.floor(radius_cells + _EPS))
    offsets = np.arange(-k, k + 1)
    sq = offsets[:, None] ** 2 + offsets[None, :] ** 2
    return (sq <= radius_cells**2 + _EPS).astype(np.float64)


def inflate_convolve(walls: BoolArray, radius_cells: float) -> BoolArray:
    """The seed's C-space: walls convolved with a disc (reference implementation, slow).

    Args:
        walls: (H, W) bool wall cells.
        radius_cells: Disc radius in cells (centre to centre).

    Returns:
        (H, W) bool, True within radius_cells of a wall cell.
    """
    from scipy import signal  # here: scipy.signal costs the planner and explorer ~50 MB of RSS

    if radius_cells < 0:
        raise ValueError("radius must be >= 0")
    grown = signal.convolve2d(walls.astype(np.float64), disc_kernel(radius_cells), mode="same")
    return np.asarray(grown > 0.5)


@numba.njit(cache=True)
def _edt_1d(f: F64Array, n: int, d: F64Array, v: npt.NDArray[np.int64], z: F64Array) -> None:
    """Lower envelope of parabolas: d[q] = min_p (q - p)^2 + f[p] (Felzenszwalb & Huttenlocher)."""
    k = 0
    v[0] = 0
    z[0] = -1e300
    z[1] = 1e300
    for q in range(1, n):
        fq = f[q] + q * q
        s = (fq - (f[v[k]] + v[k] * v[k])) / (2.0 * (q - v[k]))
        while s <= z[k]:
            k -= 1
            s = (fq - (f[v[k]] + v[k] * v[k])) / (2.0 * (q - v[k]))
        k += 1
        v[k] = q
        z[k] = s
        z[k + 1] = 1e300
    k = 0
    for q in range(n):
        while z[k + 1] < q:
            k += 1
        dq = q - v[k]
        d[q] = dq * dq + f[v[k]]


@numba.njit(cache=True)
def _squared_edt(walls: BoolArray) -> F64Array:
    h, w = walls.shape
    big = 2.0 * float(h + w) ** 2
    out = np.empty((h, w), dtype=np.float64)
    # Pass 1, along each column: exact 1-D distances by two sweeps (row-major for the cache).
    last = np.full(w, -1, dtype=np.int64)
    for r in range(h):
        for c in range(w):
            if walls[r, c]:
                last[c] = r
            lc = last[c]
            out[r, c] = big if lc < 0 else float((r - lc) * (r - lc))
    last[:] = -1
    for r in range(h - 1, -1, -1):
        for c in range(w):
            if walls[r, c]:
                last[c] = r
            lc = last[c]
            if lc >= 0:
                dd = float((lc - r) * (lc - r))
                if dd < out[r, c]:
                    out[r, c] = dd
    # Pass 2, along each row: parabola envelope over pass 1's column distances.
    n = max(h, w)
    f = np.empty(n, dtype=np.float64)
    d = np.empty(n, dtype=np.float64)
    v = np.empty(n, dtype=np.int64)
    z = np.empty(n + 1, dtype=np.float64)
    for r in range(h):
        for c in range(w):
            f[c] = out[r, c]
        _edt_1d(f, w, d, v, z)
        for c in range(w):
            out[r, c] = min(d[c], big)
    return out


def squared_distance_cells(walls: BoolArray) -> F64Array:
    """Exact squared Euclidean distance, in cells^2, from each cell centre to the nearest wall.

    Args:
        walls: (H, W) bool.

    Returns:
        (H, W) float64 squared distances (integers); 0 on walls; ``2 (H + W)^2`` if no walls.
    """
    return np.asarray(_squared_edt(np.ascontiguousarray(walls, dtype=np.bool_)))


def inflate_distance(walls: BoolArray, radius_cells: float) -> BoolArray:
    """The fast C-space mask: the same result as `inflate_convolve`, from a distance transform."""
    if radius_cells < 0:
        raise ValueError("radius must be >= 0")
    return np.asarray(squared_distance_cells(walls) <= radius_cells**2 + _EPS)


@numba.njit(cache=True)
def _blocked_and_penalty(
    sq_dist: F64Array,
    unknown: BoolArray,
    block_unknown: bool,
    cell_size_m: float,
    inflation_m: float,
    clearance_m: float,
    weight: float,
    unknown_weight: float,
) -> tuple[BoolArray, F32Array, F32Array]:
    h, w = sq_dist.shape
    blocked = np.empty((h, w), dtype=np.bool_)
    penalty = np.zeros((h, w), dtype=np.float32)
    clear = np.empty((h, w), dtype=np.float32)
    r2 = (inflation_m / cell_size_m) ** 2 + 1e-9
    span = clearance_m - inflation_m
    for r in range(h):
        for c in range(w):
            s = sq_dist[r, c]
            d = np.sqrt(s) * cell_size_m
            clear[r, c] = d
            b = s <= r2 or (block_unknown and unknown[r, c])
            blocked[r, c] = b
            if not b and span > 0.0 and weight > 0.0 and d < clearance_m:
                x = (clearance_m - d) / span
                penalty[r, c] = weight * min(x, 1.0) * min(x, 1.0)
            if not b and unknown_weight > 0.0 and unknown[r, c]:
                penalty[r, c] += unknown_weight
    return blocked, penalty, clear


def compute_cspace(
    grid: OccupancyGrid, cfg: PlannerConfig, *, occupied_threshold: int | None = None
) -> CSpace:
    """The C-space of a SLAM map (what the planner searches and the dashboard overlays).

    Args:
        grid: The SLAM map (int8 log-odds, row 0 = lowest y).
        cfg: Planner settings (thresholds, radii, keep-away cost, unknown policy).
        occupied_threshold: Overrides `cfg.occupied_threshold` (dynamic thresholding).

    Returns:
        The C-space, with clearance, keep-away penalty and connected components.
    """
    if grid.cell_size_m <= 0 or not np.isfinite(grid.cell_size_m):
        raise ValueError(f"cell size must be > 0 m, got {grid.cell_size_m}")
    threshold = cfg.occupied_threshold if occupied_threshold is None else occupied_threshold
    cells = np.asarray(grid.cells, dtype=np.int8)
    blocked, penalty, clear, unknown = _window(cells, cfg, threshold, float(grid.cell_size_m))
    return CSpace(
        blocked=blocked,
        penalty=penalty,
        clearance_m=clear,
        unknown=unknown,
        origin_x_m=float(grid.origin_x_m),
        origin_y_m=float(grid.origin_y_m),
        cell_size_m=float(grid.cell_size_m),
        occupied_threshold=int(threshold),
        max_penalty=float(penalty.max(initial=0.0)),
        reach_m=_reach_m(cfg),
    )


def _reach_m(cfg: PlannerConfig) -> float:
    return max(cfg.inflation_radius_m, cfg.clearance_distance_m)


def _window(
    cells: npt.NDArray[np.int8], cfg: PlannerConfig, threshold: int, cell_size_m: float
) -> tuple[BoolArray, F32Array, F32Array, BoolArray]:
    """(blocked, penalty, clearance, unknown) of a block of cells, as `compute_cspace`."""
    walls = wall_mask(cells, threshold)
    unknown = (cells >= cfg.free_threshold) & ~walls
    blocked, penalty, clear = _blocked_and_penalty(
        squared_distance_cells(walls),
        unknown,
        not cfg.unknown_as_free,
        cell_size_m,
        float(cfg.inflation_radius_m),
        float(cfg.clearance_distance_m),
        float(cfg.clearance_weight),
        unknown_penalty(cfg),
    )
    return blocked, penalty, clear, unknown


def unknown_penalty(cfg: PlannerConfig) -> float:
    """The extra cost of entering an unknown cell under `cfg` (0 when unknown is blocked)."""
    return float(cfg.unknown_weight) if cfg.unknown_as_free else 0.0


CellWindow = tuple[int, int, int, int]
"""(row0, col0, row1, col1) of array cells, ends exclusive."""

FULL_UPDATE_SHARE = 0.25
"""`update_cspace` recomputes the whole C-space when the windows cover more than this share."""


def update_cspace(
    space: CSpace, cells: npt.NDArray[np.int8], changed: Sequence[CellWindow], cfg: PlannerConfig
) -> CSpace:
    """The C-space of `cells` (same shape and frame as `space`) after the cells in `changed`
    changed: only the windows around them are recomputed, in `space`'s arrays (which the
    result shares; `space` is not to be used afterwards).

    Args:
        space: The C-space of the cells before the change.
        cells: (H, W) int8 log-odds now.
        changed: Windows of changed cells (row0, col0, row1, col1), array cells.
        cfg: The planner settings `space` was made with.
    """
    h, w = cells.shape
    if (h, w) != space.blocked.shape:
        raise ValueError(f"cells {cells.shape} do not match the C-space {space.blocked.shape}")
    grid = OccupancyGrid(cells, space.origin_x_m, space.origin_y_m, space.cell_size_m)
    area = sum((r1 - r0) * (c1 - c0) for r0, c0, r1, c1 in changed)
    if area > FULL_UPDATE_SHARE * h * w:
        return compute_cspace(grid, cfg, occupied_threshold=space.occupied_threshold)
    margin = math.ceil(_reach_m(cfg) / space.cell_size_m) + 1
    balls = dict(space.ball_cache)
    for r0, c0, r1, c1 in changed:
        # cells within `margin` of the change may change; they depend on walls within `margin`
        ir0, ic0 = max(0, r0 - margin), max(0, c0 - margin)
        ir1, ic1 = min(h, r1 + margin), min(w, c1 + margin)
        or0, oc0 = max(0, ir0 - margin), max(0, ic0 - margin)
        or1, oc1 = min(h, ir1 + margin), min(w, ic1 + margin)
        if ir0 >= ir1 or ic0 >= ic1:
            continue
        parts = _window(
            np.ascontiguousarray(cells[or0:or1, oc0:oc1]),
            cfg,
            space.occupied_threshold,
            space.cell_size_m,
        )
        inner = (slice(ir0 - or0, ir1 - or0), slice(ic0 - oc0, ic1 - oc0))
        for target, part in zip(
            (space.blocked, space.penalty, space.clearance_m, space.unknown), parts, strict=True
        ):
            target[ir0:ir1, ic0:ic1] = part[inner]
        for key, radius in balls.items():
            gr, gc, weight = key
            d2 = _nearest_cheap_sq(space.blocked, space.penalty, ir0, ic0, ir1, ic1, gr, gc, weight)
            if d2 >= 0 and d2 < radius * radius:
                balls[key] = math.sqrt(d2)
    bound = float(cfg.clearance_weight) if cfg.clearance_distance_m > cfg.inflation_radius_m else 0
    bound += unknown_penalty(cfg)
    return replace(space, max_penalty=max(space.max_penalty, bound), _labels=[], _balls=balls)


@numba.njit(cache=True)
def _nearest_cheap_sq(
    blocked: BoolArray,
    penalty: F32Array,
    r0: int,
    c0: int,
    r1: int,
    c1: int,
    gr: int,
    gc: int,
    weight: float,
) -> int:
    """Squared distance, cells, from (gr, gc) to the nearest free cell of the window
    [r0, r1) x [c0, c1) whose penalty is below `weight`; -1 if none."""
    best = -1
    for r in range(r0, r1):
        for c in range(c0, c1):
            if not blocked[r, c] and penalty[r, c] < weight:
                d2 = (r - gr) * (r - gr) + (c - gc) * (c - gc)
                if best < 0 or d2 < best:
                    best = d2
    return best


def grow_cspace(
    space: CSpace,
    shape: tuple[int, int],
    row0: int,
    col0: int,
    *,
    unknown_blocked: bool,
    unknown_cost: float = 0.0,
) -> CSpace:
    """`space` placed at (row0, col0) of a larger array of unknown cells (the map's array grew;
    the new cells have no walls, and none of the old walls reaches them: the map keeps a margin
    of unknown cells). Its origin moves to the larger array's corner.

    Args:
        space: The C-space.
        shape: (H, W) of the larger array.
        row0: Row of the larger array where `space`'s row 0 goes.
        col0: Column of it.
        unknown_blocked: Unknown cells are blocked (`PlannerConfig.unknown_as_free` False).
        unknown_cost: Penalty of the new (unknown) cells (`unknown_penalty(cfg)`).
    """
    h, w = space.blocked.shape
    if row0 < 0 or col0 < 0 or row0 + h > shape[0] or col0 + w > shape[1]:
        raise ValueError("the C-space does not fit the larger array there")
    before, after = (row0, col0), (shape[0] - row0 - h, shape[1] - col0 - w)
    return pad_cspace(
        space, before, after, unknown_blocked=unknown_blocked, unknown_cost=unknown_cost
    )


def pad_cspace(
    space: CSpace,
    before: tuple[int, int],
    after: tuple[int, int],
    *,
    unknown_blocked: bool,
    unknown_cost: float = 0.0,
) -> CSpace:
    """`space` with unknown cells added around it: `before` (rows, cols) below / left and
    `after` (rows, cols) above / right, each with penalty `unknown_cost` (none if blocked).
    Walls of `space` must not reach its edge."""
    pad = ((before[0], after[0]), (before[1], after[1]))
    cell = space.cell_size_m
    far = np.float32(np.sqrt(2.0) * (sum(space.blocked.shape) + sum(before) + sum(after)) * cell)
    return CSpace(
        blocked=np.pad(space.blocked, pad, constant_values=unknown_blocked),
        penalty=np.pad(
            space.penalty, pad, constant_values=0.0 if unknown_blocked else unknown_cost
        ),
        clearance_m=np.pad(space.clearance_m, pad, constant_values=far),
        unknown=np.pad(space.unknown, pad, constant_values=True),
        origin_x_m=space.origin_x_m - before[1] * cell,
        origin_y_m=space.origin_y_m - before[0] * cell,
        cell_size_m=cell,
        occupied_threshold=space.occupied_threshold,
        max_penalty=max(space.max_penalty, 0.0 if unknown_blocked else unknown_cost),
        reach_m=space.reach_m,
    )


@numba.njit(cache=True)
def _coarsen(
    blocked: BoolArray,
    penalty: F32Array,
    clearance: F32Array,
    unknown: BoolArray,
    factor: int,
    pad_blocked: bool,
    pad_penalty: float,
    pad_clearance: float,
) -> tuple[BoolArray, F32Array, F32Array, BoolArray]:
    """`coarsen_cspace`'s merge: any / max / min / all over each factor x factor block, the
    cells past the array's edge counting as unknown cells (`pad_*`)."""
    h, w = blocked.shape
    rows, cols = -(-h // factor), -(-w // factor)
    out_b = np.zeros((rows, cols), dtype=np.bool_)
    out_p = np.zeros((rows, cols), dtype=np.float32)
    out_c = np.empty((rows, cols), dtype=np.float32)
    out_u = np.ones((rows, cols), dtype=np.bool_)
    for i in range(rows):
        for j in range(cols):
            b, p, c, u = False, np.float32(-1.0), np.float32(np.inf), True
            for r in range(i * factor, i * factor + factor):
                for q in range(j * factor, j * factor + factor):
                    if r < h and q < w:
                        b = b or blocked[r, q]
                        p = max(p, penalty[r, q])
                        c = min(c, clearance[r, q])
                        u = u and unknown[r, q]
                    else:
                        b = b or pad_blocked
                        p = max(p, np.float32(pad_penalty))
                        c = min(c, np.float32(pad_clearance))
            out_b[i, j], out_p[i, j], out_c[i, j], out_u[i, j] = b, p, c, u
    return out_b, out_p, out_c, out_u


def coarsen_cspace(
    space: CSpace, factor: int, *, unknown_blocked: bool, unknown_cost: float = 0.0
) -> CSpace:
    """`space` with `factor` x `factor` cells merged: a merged cell is blocked if any of its
    cells is, costs the largest keep-away penalty of them, and has their smallest clearance
    (the array is padded with unknown cells to a whole number of merged cells)."""
    if factor <= 1:
        return space
    h, w = space.blocked.shape
    ph, pw = -(-h // factor) * factor - h, -(-w // factor) * factor - w
    far = float(np.float32(np.sqrt(2.0) * (h + w + ph + pw) * space.cell_size_m))  # pad_cspace's
    blocked, penalty, clearance, unknown = _coarsen(
        space.blocked,
        space.penalty,
        space.clearance_m,
        space.unknown,
        factor,
        unknown_blocked,
        0.0 if unknown_blocked else unknown_cost,
        far,
    )
    return CSpace(
        blocked=blocked,
        penalty=penalty,
        clearance_m=clearance,
        unknown=unknown,
        origin_x_m=space.origin_x_m,
        origin_y_m=space.origin_y_m,
        cell_size_m=space.cell_size_m * factor,
        occupied_threshold=space.occupied_threshold,
        max_penalty=space.max_penalty,
        reach_m=space.reach_m,
    )
