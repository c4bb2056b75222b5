"""Configuration space: the SLAM map's walls grown by a disc, with a keep-away cost near walls.

Two ways to grow the walls give the same mask:

* `inflate_convolve`: the seed's way, a 2-D convolution with a circular filter
  (``scipy.signal.convolve2d(mode="same")``), O(N r^2); kept as the reference and the bench
  baseline.
* `inflate_distance`: an exact squared Euclidean distance transform (Felzenszwalb &
  Huttenlocher, "Distance Transforms of Sampled Functions", 2012) compiled with numba, O(N),
  thresholded at the radius. The same transform gives every cell's clearance, from which the
  keep-away cost follows. This is the one `compute_cspace` uses.

Reachability is precomputed as connected components (`scipy.ndimage.label`), so a planner can
answer "no path" at once. Diagonal steps may not cut corners (both side cells must be free), so
8-connected reachability equals 4-connected components.
"""

from __future__ import annotations

from dataclasses import dataclass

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
            centre, m (capped at a large value when the map has no walls).
        labels: (H, W) int32 connected components of the free cells (4-connected), 0 on blocked
            cells; two free cells are connected iff their labels are equal.
        unknown: (H, W) bool, cells whose log-odds lies in the unknown band.
        origin_x_m: World x of cell (0, 0)'s corner, m.
        origin_y_m: World y of cell (0, 0)'s corner, m.
        cell_size_m: Cell side, m.
        occupied_threshold: The log-odds threshold these walls were drawn at.
        max_penalty: Largest keep-away penalty (0: uniform step costs).
    """

    blocked: BoolArray
    penalty: F32Array
    clearance_m: F32Array
    labels: I32Array
    unknown: BoolArray
    origin_x_m: float
    origin_y_m: float
    cell_size_m: float
    occupied_threshold: int
    max_penalty: float = 0.0

    @property
    def width(self) -> int:
        return int(self.blocked.shape[1])

    @property
    def height(self) -> int:
        return int(self.blocked.shape[0])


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
    walls = wall_mask(cells, threshold)
    unknown = (cells >= cfg.free_threshold) & ~walls
    blocked, penalty, clear = _blocked_and_penalty(
        squared_distance_cells(walls),
        unknown,
        not cfg.unknown_as_free,
        float(grid.cell_size_m),
        float(cfg.inflation_radius_m),
        float(cfg.clearance_distance_m),
        float(cfg.clearance_weight),
    )
    labels, _ = ndimage.label(~blocked)
    return CSpace(
        blocked=blocked,
        penalty=penalty,
        clearance_m=clear,
        labels=labels.astype(np.int32, copy=False),
        unknown=unknown,
        origin_x_m=float(grid.origin_x_m),
        origin_y_m=float(grid.origin_y_m),
        cell_size_m=float(grid.cell_size_m),
        occupied_threshold=int(threshold),
        max_penalty=float(penalty.max(initial=0.0)),
    )
