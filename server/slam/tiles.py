"""A CoreSLAM map that grows in square tiles: no fixed size, memory in proportion to the area seen.

Values follow `grid.py` (uint16: 0 obstacle, 65535 free, 32768 unknown). Cells are indexed
from the world origin: cell (i, j) spans x ∈ [i·c, (i+1)·c), y ∈ [j·c, (j+1)·c) for cell size
c, so a map never moves when it grows. Tiles of `TILE_CELLS`² cells are allocated where rays
pass, kept in one pool array `(capacity, T, T)` and found through an index of tile slots over
the tiles' bounding box (one int32 per tile, so the index stays small).

Every change bumps the map's `generation`; each tile remembers the generation of its last
change, so `changed_since(g)` gives exactly the tiles a listener that saw generation g lacks.

The kernels take the pool and index and work in *index pixels*: fractional cells counted from
the corner of the index's first tile, so they are never negative inside the index.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from botlab.types import OccupancyGrid
from server.slam.grid import _LOG_ODDS, FREE, OBSTACLE, UNKNOWN
from server.slam.jit import kernel

TILE_SHIFT = 6
TILE_CELLS = 1 << TILE_SHIFT
"""Side of a tile, cells (64: 0.8 m at 1.25 cm cells, 3.2 m at 5 cm)."""
_INDEX_MARGIN_TILES = 4
"""The index grows by this many tiles beyond what is needed, so it is rarely reallocated."""

Pool = npt.NDArray[np.uint16]
Index = npt.NDArray[np.int32]
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Tile:
    """One tile of a map in the MBot int8 convention, for a listener that mirrors the map.

    Attributes:
        tx, ty: Tile coordinates: the tile covers cells [tx·T, (tx+1)·T) × [ty·T, (ty+1)·T).
        grid: The tile's cells as an `OccupancyGrid` (T × T, origin at the tile's corner).
        generation: The map generation of the tile's last change.
    """

    tx: int
    ty: int
    grid: OccupancyGrid
    generation: int


@kernel(inline=True)
def _read(pool: Pool, index: Index, ix: int, iy: int) -> int:
    """The value of index cell (ix, iy); UNKNOWN outside the index or in an empty tile."""
    if ix < 0 or iy < 0:
        return UNKNOWN
    tx = ix >> TILE_SHIFT
    ty = iy >> TILE_SHIFT
    if tx >= index.shape[1] or ty >= index.shape[0]:
        return UNKNOWN
    slot = index[ty, tx]
    if slot < 0:
        return UNKNOWN
    return int(pool[slot, iy & (TILE_CELLS - 1), ix & (TILE_CELLS - 1)])


@kernel()
def _blend_ray(
    pool: Pool,
    index: Index,
    tile_gen: npt.NDArray[np.int64],
    generation: int,
    x0: float,
    y0: float,
    end_x: float,
    end_y: float,
    is_hit: bool,
    hole_half_px: float,
    weight: int,
    profile: bool,
) -> None:
    """One ray into the tiles: its free part (profile False) or its hit profile (True).

    The profile is `grid.map_update`'s: free up to hole/2 before the hit, a linear dip to
    OBSTACLE at the hit and back up behind it, evaluated at cell centres.
    """
    dx = end_x - x0
    dy = end_y - y0
    hit_dist = math.sqrt(dx * dx + dy * dy)
    if hit_dist < 1e-9:
        return
    reach = hit_dist + hole_half_px if is_hit else hit_dist
    n = int(max(abs(dx), abs(dy)) * reach / hit_dist) + 1
    sx = dx * reach / hit_dist / n
    sy = dy * reach / hit_dist / n
    ux = dx / hit_dist
    uy = dy / hit_dist
    ramp = hit_dist - hole_half_px if is_hit else np.inf
    keep = 256 - weight
    px = -1
    py = -1
    for k in range(n + 1):
        ix = int(np.floor(x0 + k * sx))
        iy = int(np.floor(y0 + k * sy))
        if ix == px and iy == py:
            continue
        px = ix
        py = iy
        if ix < 0 or iy < 0:
            continue
        tx = ix >> TILE_SHIFT
        ty = iy >> TILE_SHIFT
        if tx >= index.shape[1] or ty >= index.shape[0] or index[ty, tx] < 0:
            continue
        along = (ix + 0.5 - x0) * ux + (iy + 0.5 - y0) * uy
        if along < ramp:
            if profile:
                continue
            target = float(FREE)
        elif not profile:
            break
        elif along <= hit_dist:
            target = FREE + (OBSTACLE - FREE) * min((along - ramp) / hole_half_px, 1.0)
        else:
            target = OBSTACLE + (FREE - OBSTACLE) * min((along - hit_dist) / hole_half_px, 1.0)
        slot = index[ty, tx]
        cy = iy & (TILE_CELLS - 1)
        cx = ix & (TILE_CELLS - 1)
        pool[slot, cy, cx] = (keep * int(pool[slot, cy, cx]) + weight * int(target)) >> 8
        tile_gen[slot] = generation


@kernel(
    "void(u2[:, :, ::1], i4[:, ::1], i8[::1], i8, f8[::1], f8[::1], f8[::1], "
    "f8[::1], b1[::1], f8, i8, i8)"
)
def tiles_update(
    pool: Pool,
    index: Index,
    tile_gen: npt.NDArray[np.int64],
    generation: int,
    origin_x_px: FloatArray,
    origin_y_px: FloatArray,
    end_x_px: FloatArray,
    end_y_px: FloatArray,
    is_hit: npt.NDArray[np.bool_],
    hole_half_px: float,
    quality: int,
    free_quality: int,
) -> None:
    """Blend a scan's rays into the tiles (index pixels), every free part before any profile.

    Rays that leave the allocated tiles are cut there (the caller allocates their tiles).
    """
    for phase in range(2):
        for i in range(origin_x_px.shape[0]):
            if phase == 1 and not is_hit[i]:
                continue
            weight = quality if is_hit[i] else free_quality
            if weight > 0:
                _blend_ray(
                    pool,
                    index,
                    tile_gen,
                    generation,
                    origin_x_px[i],
                    origin_y_px[i],
                    end_x_px[i],
                    end_y_px[i],
                    is_hit[i],
                    hole_half_px,
                    weight,
                    phase == 1,
                )


@kernel(inline=True)
def _bilinear(pool: Pool, index: Index, fx: float, fy: float) -> tuple[float, float, float, bool]:
    """Map value at index pixel (fx, fy) between cell centres, its gradient (per pixel), and
    whether all four cells around it were ever observed (a never-seen cell is exactly
    UNKNOWN: any blend moves it)."""
    gx = fx - 0.5
    gy = fy - 0.5
    ix = int(np.floor(gx))
    iy = int(np.floor(gy))
    ax = gx - ix
    ay = gy - iy
    r00 = _read(pool, index, ix, iy)
    r10 = _read(pool, index, ix + 1, iy)
    r01 = _read(pool, index, ix, iy + 1)
    r11 = _read(pool, index, ix + 1, iy + 1)
    seen = r00 != UNKNOWN and r10 != UNKNOWN and r01 != UNKNOWN and r11 != UNKNOWN
    v00 = float(r00)
    v10 = float(r10)
    v01 = float(r01)
    v11 = float(r11)
    low = v00 + ax * (v10 - v00)
    high = v01 + ax * (v11 - v01)
    value = low + ay * (high - low)
    d_x = (1.0 - ay) * (v10 - v00) + ay * (v11 - v01)
    d_y = high - low
    return value, d_x, d_y, seen


@kernel("f8(u2[:, :, ::1], i4[:, ::1], f8[::1], f8[::1], f8, f8, f8)")
def tiles_score(
    pool: Pool,
    index: Index,
    hit_x_px: FloatArray,
    hit_y_px: FloatArray,
    x_px: float,
    y_px: float,
    theta_rad: float,
) -> float:
    """Mean bilinear map value under the hits of a pose, of FREE (0 all on walls … 1 all free).

    Hits next to never-observed cells are left out: the map says nothing there, and counting
    them (as unknown, half-way between wall and free) pulls a pose back into the known part
    of the map, e.g. backwards along a corridor being mapped. None left: 1.
    """
    c = math.cos(theta_rad)
    s = math.sin(theta_rad)
    total = 0.0
    used = 0
    for i in range(hit_x_px.shape[0]):
        fx = x_px + c * hit_x_px[i] - s * hit_y_px[i]
        fy = y_px + s * hit_x_px[i] + c * hit_y_px[i]
        value, _, _, seen = _bilinear(pool, index, fx, fy)
        if seen:
            total += value
            used += 1
    if used == 0:
        return 1.0
    return float(total / used / FREE)


@kernel("f8(u2[:, :, ::1], i4[:, ::1], f8[::1], f8[::1], f8, f8, f8, i8)")
def tiles_occupied_fraction(
    pool: Pool,
    index: Index,
    hit_x_px: FloatArray,
    hit_y_px: FloatArray,
    x_px: float,
    y_px: float,
    theta_rad: float,
    threshold: int,
) -> float:
    """Fraction of the hits that land on cells below `threshold` (believed occupied)."""
    n = hit_x_px.shape[0]
    if n == 0:
        return 0.0
    c = math.cos(theta_rad)
    s = math.sin(theta_rad)
    inside = 0
    for i in range(n):
        ix = int(np.floor(x_px + c * hit_x_px[i] - s * hit_y_px[i]))
        iy = int(np.floor(y_px + s * hit_x_px[i] + c * hit_y_px[i]))
        if _read(pool, index, ix, iy) < threshold:
            inside += 1
    return float(inside / n)


@kernel()
def _fit_cost(
    pool: Pool,
    index: Index,
    hit_x_px: FloatArray,
    hit_y_px: FloatArray,
    x_px: float,
    y_px: float,
    theta_rad: float,
) -> float:
    """Mean of (value / FREE)² over the hits next to observed cells (1 if none)."""
    c = math.cos(theta_rad)
    s = math.sin(theta_rad)
    total = 0.0
    used = 0
    for i in range(hit_x_px.shape[0]):
        fx = x_px + c * hit_x_px[i] - s * hit_y_px[i]
        fy = y_px + s * hit_x_px[i] + c * hit_y_px[i]
        value, _, _, seen = _bilinear(pool, index, fx, fy)
        if seen:
            r = value / FREE
            total += r * r
            used += 1
    return total / used if used else 1.0


@kernel()
def _solve3(a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """x with a·x = b for a (3, 3) non-singular `a` (Gaussian elimination, partial pivoting).

    By hand rather than `np.linalg.solve`: numba's LAPACK comes from SciPy, whose import
    costs a third of a second at every start-up for one 3 × 3 system per iteration.
    """
    m = a.copy()
    x = b.copy()
    for col in range(3):
        pivot = col
        for row in range(col + 1, 3):
            if abs(m[row, col]) > abs(m[pivot, col]):
                pivot = row
        if pivot != col:
            for k in range(3):
                m[col, k], m[pivot, k] = m[pivot, k], m[col, k]
            x[col], x[pivot] = x[pivot], x[col]
        for row in range(col + 1, 3):
            factor = m[row, col] / m[col, col]
            for k in range(col, 3):
                m[row, k] -= factor * m[col, k]
            x[row] -= factor * x[col]
    for row in range(2, -1, -1):
        total = x[row]
        for k in range(row + 1, 3):
            total -= m[row, k] * x[k]
        x[row] = total / m[row, row]
    return x


@kernel(
    "Tuple((f8, f8, f8, f8))(u2[:, :, ::1], i4[:, ::1], f8[::1], f8[::1], f8, f8, "
    "f8, i8, f8, f8, f8, f8)"
)
def tiles_refine(
    pool: Pool,
    index: Index,
    hit_x_px: FloatArray,
    hit_y_px: FloatArray,
    x_px: float,
    y_px: float,
    theta_rad: float,
    iterations: int,
    max_step_px: float,
    max_shift_px: float,
    prior_xy: float,
    prior_theta: float,
) -> tuple[float, float, float, float]:
    """Gauss-Newton (Levenberg-Marquardt damped) fit of the hits to the walls of the map.

    Minimises mean (M(pᵢ)/FREE)² over the hits, M the bilinear map (Hector SLAM, Kohlbrecher
    et al. 2011), plus a prior prior_xy·|Δxy|² + prior_theta·Δθ² towards the start (as
    Cartographer's Ceres matcher weighs its translation and rotation from the prediction):
    where the scan does not tell (along a plain corridor), the fit stays put instead of
    wandering. In index pixels. A step that does not lower the cost is retried with more
    damping; steps are clipped to `max_step_px` (and max_step_px / 10 rad), and the result
    stays within `max_shift_px` of the start.

    Returns:
        (x_px, y_px, theta_rad, mean value of FREE under the hits at the result).
    """
    n = hit_x_px.shape[0]
    best_x = x_px
    best_y = y_px
    best_t = theta_rad
    cost = _fit_cost(pool, index, hit_x_px, hit_y_px, x_px, y_px, theta_rad)
    damping = 1e-3
    for _ in range(iterations):
        c = math.cos(best_t)
        s = math.sin(best_t)
        h = np.zeros((3, 3))
        g = np.zeros(3)
        used = 0
        for i in range(n):
            hx = hit_x_px[i]
            hy = hit_y_px[i]
            fx = best_x + c * hx - s * hy
            fy = best_y + s * hx + c * hy
            value, d_x, d_y, seen = _bilinear(pool, index, fx, fy)
            if not seen:
                continue
            used += 1
            r = value / FREE
            j0 = d_x / FREE
            j1 = d_y / FREE
            j2 = (d_x * (-s * hx - c * hy) + d_y * (c * hx - s * hy)) / FREE
            g[0] += j0 * r
            g[1] += j1 * r
            g[2] += j2 * r
            h[0, 0] += j0 * j0
            h[0, 1] += j0 * j1
            h[0, 2] += j0 * j2
            h[1, 1] += j1 * j1
            h[1, 2] += j1 * j2
            h[2, 2] += j2 * j2
        if used == 0:
            break
        h[1, 0] = h[0, 1]
        h[2, 0] = h[0, 2]
        h[2, 1] = h[1, 2]
        h /= used
        g /= used
        h[0, 0] += prior_xy
        h[1, 1] += prior_xy
        h[2, 2] += prior_theta
        g[0] += prior_xy * (best_x - x_px)
        g[1] += prior_xy * (best_y - y_px)
        g[2] += prior_theta * (best_t - theta_rad)
        total = cost + prior_xy * ((best_x - x_px) ** 2 + (best_y - y_px) ** 2)
        total += prior_theta * (best_t - theta_rad) ** 2
        floor = 1e-9 * max(h[0, 0], h[1, 1], h[2, 2], 1e-12)
        improved = False
        for _try in range(4):
            # Marquardt's damping, per axis: a weakly constrained axis (along a corridor)
            # still moves as far as its own curvature allows.
            a = h.copy()
            for k in range(3):
                a[k, k] += damping * max(h[k, k], floor)
            step = _solve3(a, -g)
            step_xy = math.hypot(step[0], step[1])
            if step_xy > max_step_px:
                step *= max_step_px / step_xy
            if abs(step[2]) > max_step_px / 10.0:
                step *= max_step_px / 10.0 / abs(step[2])
            cx = best_x + step[0]
            cy = best_y + step[1]
            ct = best_t + step[2]
            off = math.hypot(cx - x_px, cy - y_px)
            if off > max_shift_px:
                cx = x_px + (cx - x_px) * max_shift_px / off
                cy = y_px + (cy - y_px) * max_shift_px / off
            fit = _fit_cost(pool, index, hit_x_px, hit_y_px, cx, cy, ct)
            trial = fit + prior_xy * ((cx - x_px) ** 2 + (cy - y_px) ** 2)
            trial += prior_theta * (ct - theta_rad) ** 2
            if trial < total:
                best_x = cx
                best_y = cy
                best_t = ct
                cost = fit
                damping = max(damping * 0.3, 1e-6)
                improved = True
                break
            damping *= 10.0
        if not improved or (abs(step[0]) + abs(step[1]) < 1e-3 and abs(step[2]) < 1e-5):
            break
    return (
        best_x,
        best_y,
        best_t,
        tiles_score(pool, index, hit_x_px, hit_y_px, best_x, best_y, best_t),
    )


@kernel("void(u2[:, :, ::1], i4[:, ::1], i8, i8, u2[:, ::1])")
def _gather(pool: Pool, index: Index, ix0: int, iy0: int, out: Pool) -> None:
    """Copy the index cells [ix0, ix0 + W) × [iy0, iy0 + H) into `out` (UNKNOWN where empty),
    a tile's rows at a time."""
    height, width = out.shape
    out[:, :] = UNKNOWN
    ty_first = max(iy0, 0) >> TILE_SHIFT
    ty_last = min((iy0 + height - 1) >> TILE_SHIFT, index.shape[0] - 1)
    tx_first = max(ix0, 0) >> TILE_SHIFT
    tx_last = min((ix0 + width - 1) >> TILE_SHIFT, index.shape[1] - 1)
    if iy0 + height <= 0 or ix0 + width <= 0:
        return
    for ty in range(ty_first, ty_last + 1):
        for tx in range(tx_first, tx_last + 1):
            slot = index[ty, tx]
            if slot < 0:
                continue
            y_lo = max(ty * TILE_CELLS, iy0)
            y_hi = min((ty + 1) * TILE_CELLS, iy0 + height)
            x_lo = max(tx * TILE_CELLS, ix0)
            x_hi = min((tx + 1) * TILE_CELLS, ix0 + width)
            for y in range(y_lo, y_hi):
                out[y - iy0, x_lo - ix0 : x_hi - ix0] = pool[
                    slot, y - ty * TILE_CELLS, x_lo - tx * TILE_CELLS : x_hi - tx * TILE_CELLS
                ]


@kernel("void(f8[::1], f8[::1], f8[::1], f8[::1], f8, f8, i8, i8, b1[:, ::1])")
def _mark_tiles(
    ox: FloatArray,
    oy: FloatArray,
    ex: FloatArray,
    ey: FloatArray,
    pad_m: float,
    tile_m: float,
    tx0: int,
    ty0: int,
    mask: npt.NDArray[np.bool_],
) -> None:
    """Mark in `mask` (tiles from (tx0, ty0)) the tiles each ray passes, sampled every half
    tile, and the corners of a pad-sized box around each end."""
    inv = 1.0 / tile_m
    for i in range(ox.shape[0]):
        dx = ex[i] - ox[i]
        dy = ey[i] - oy[i]
        steps = int(math.sqrt(dx * dx + dy * dy) / (0.5 * tile_m)) + 1
        for k in range(steps + 1):
            f = k / steps
            mask[
                int(np.floor((oy[i] + f * dy) * inv)) - ty0,
                int(np.floor((ox[i] + f * dx) * inv)) - tx0,
            ] = True
        for a in (-pad_m, pad_m):
            for b in (-pad_m, pad_m):
                mask[
                    int(np.floor((ey[i] + b) * inv)) - ty0, int(np.floor((ex[i] + a) * inv)) - tx0
                ] = True


@kernel("void(u2[:, :, ::1], i4[:, ::1], i8, i8, u2[:, ::1])")
def _scatter(pool: Pool, index: Index, ix0: int, iy0: int, values: Pool) -> None:
    """Write `values` into the index cells from (ix0, iy0) (their tiles must exist)."""
    height, width = values.shape
    for r in range(height):
        iy = iy0 + r
        for q in range(width):
            ix = ix0 + q
            slot = index[iy >> TILE_SHIFT, ix >> TILE_SHIFT]
            pool[slot, iy & (TILE_CELLS - 1), ix & (TILE_CELLS - 1)] = values[r, q]


class TiledMap:
    """The growing CoreSLAM map.

    Args:
        cell_size_m: Side of one cell, m.
    """

    def __init__(self, cell_size_m: float) -> None:
        if not cell_size_m > 0:
            raise ValueError("cell_size_m must be > 0")
        self.cell_size_m = float(cell_size_m)
        self.generation = 0
        self.clear()

    def clear(self) -> None:
        """Forget every cell (the generation keeps counting, so listeners see the change)."""
        self.pool: Pool = np.full((16, TILE_CELLS, TILE_CELLS), UNKNOWN, dtype=np.uint16)
        self.tile_gen = np.zeros(16, dtype=np.int64)
        self.tile_xy: list[tuple[int, int]] = []
        self.index: Index = np.full((1, 1), -1, dtype=np.int32)
        self.tx0 = 0
        self.ty0 = 0
        self.generation += 1
        self._cleared_at = self.generation

    # --- geometry ---------------------------------------------------------------------------

    @property
    def tile_count(self) -> int:
        """Tiles allocated."""
        return len(self.tile_xy)

    @property
    def memory_bytes(self) -> int:
        """Bytes held by the pool and the index."""
        return int(self.pool.nbytes + self.index.nbytes + self.tile_gen.nbytes)

    def to_index_px(self, x_m: float, y_m: float) -> tuple[float, float]:
        """A world point (m) in index pixels."""
        inv = 1.0 / self.cell_size_m
        return x_m * inv - self.tx0 * TILE_CELLS, y_m * inv - self.ty0 * TILE_CELLS

    def index_px_to_world(self, x_px: float, y_px: float) -> tuple[float, float]:
        """The inverse of `to_index_px`."""
        c = self.cell_size_m
        return (x_px + self.tx0 * TILE_CELLS) * c, (y_px + self.ty0 * TILE_CELLS) * c

    # --- allocation -------------------------------------------------------------------------

    def ensure_tiles(self, tiles: npt.NDArray[np.int64], *, distinct: bool = False) -> None:
        """Allocate the tiles (K, 2) of world tile coordinates (tx, ty) that are missing.

        Args:
            tiles: (K, 2) tile coordinates, in any order, repeats allowed ...
            distinct: ... unless True: then each at most once, in (tx, ty) order (as
                `tiles_along` gives them), and they are not sorted again.
        """
        if tiles.size == 0:
            return
        tiles = tiles.reshape(-1, 2)
        if not distinct:
            keys = np.unique((tiles[:, 0] << 32) + (tiles[:, 1] + (1 << 31)))
            tiles = np.stack([keys >> 32, (keys & 0xFFFFFFFF) - (1 << 31)], axis=1)
        self._grow_index(
            int(tiles[:, 0].min()),
            int(tiles[:, 1].min()),
            int(tiles[:, 0].max()),
            int(tiles[:, 1].max()),
        )
        rows = tiles[:, 1] - self.ty0
        cols = tiles[:, 0] - self.tx0
        missing = tiles[self.index[rows, cols] < 0]
        for tx, ty in missing:
            slot = len(self.tile_xy)
            if slot >= self.pool.shape[0]:
                grown = np.full((2 * slot, TILE_CELLS, TILE_CELLS), UNKNOWN, dtype=np.uint16)
                grown[:slot] = self.pool
                self.pool = grown
                self.tile_gen = np.concatenate([self.tile_gen, np.zeros(slot, np.int64)])
            self.index[ty - self.ty0, tx - self.tx0] = slot
            self.tile_xy.append((int(tx), int(ty)))
            self.tile_gen[slot] = self.generation

    def _grow_index(self, tx_min: int, ty_min: int, tx_max: int, ty_max: int) -> None:
        height, width = self.index.shape
        empty = not self.tile_xy
        if (
            not empty
            and tx_min >= self.tx0
            and ty_min >= self.ty0
            and tx_max < self.tx0 + width
            and ty_max < self.ty0 + height
        ):
            return
        m = _INDEX_MARGIN_TILES
        if empty:
            new_x0, new_y0 = tx_min - m, ty_min - m
            new_x1, new_y1 = tx_max + m, ty_max + m
        else:
            new_x0, new_y0 = min(self.tx0, tx_min - m), min(self.ty0, ty_min - m)
            new_x1 = max(self.tx0 + width - 1, tx_max + m)
            new_y1 = max(self.ty0 + height - 1, ty_max + m)
        index = np.full((new_y1 - new_y0 + 1, new_x1 - new_x0 + 1), -1, dtype=np.int32)
        for slot, (tx, ty) in enumerate(self.tile_xy):
            index[ty - new_y0, tx - new_x0] = slot
        self.index, self.tx0, self.ty0 = index, new_x0, new_y0

    def tiles_along(
        self, ox_m: FloatArray, oy_m: FloatArray, ex_m: FloatArray, ey_m: FloatArray, pad_m: float
    ) -> npt.NDArray[np.int64]:
        """World tile coordinates (K, 2) that rays from (ox, oy) to (ex, ey), extended by
        `pad_m` past their ends, pass through (sampled every half tile, plus the corners of a
        pad-sized box around each end); each once, in (tx, ty) order."""
        tile_m = TILE_CELLS * self.cell_size_m
        xs = np.concatenate([ox_m, ex_m])
        ys = np.concatenate([oy_m, ey_m])
        tx0 = math.floor((float(xs.min()) - pad_m) / tile_m)
        ty0 = math.floor((float(ys.min()) - pad_m) / tile_m)
        tx1 = math.floor((float(xs.max()) + pad_m) / tile_m)
        ty1 = math.floor((float(ys.max()) + pad_m) / tile_m)
        mask = np.zeros((ty1 - ty0 + 1, tx1 - tx0 + 1), dtype=np.bool_)
        _mark_tiles(ox_m, oy_m, ex_m, ey_m, pad_m, tile_m, tx0, ty0, mask)
        cols, rows = np.nonzero(mask.T)
        return np.stack([cols + tx0, rows + ty0], axis=1).astype(np.int64)

    # --- updates ----------------------------------------------------------------------------

    def insert_rays(
        self,
        ox_m: FloatArray,
        oy_m: FloatArray,
        ex_m: FloatArray,
        ey_m: FloatArray,
        is_hit: npt.NDArray[np.bool_],
        *,
        hole_width_m: float,
        quality: int,
        free_quality: int,
    ) -> None:
        """Blend rays given in world metres (origins and ends) into the map.

        Args:
            ox_m, oy_m, ex_m, ey_m: (N,) ray origins and ends (the hit, or the end of a
                no-return ray traced as free), m.
            is_hit: (N,) True where the ray ends on an obstacle.
            hole_width_m: Width of the obstacle profile around a hit, m.
            quality: Blending weight of hit rays, of 256.
            free_quality: Blending weight of no-return rays, of 256.
        """
        if ox_m.size == 0:
            return
        hole_half_px = max(0.5, 0.5 * hole_width_m / self.cell_size_m)
        tiles = self.tiles_along(ox_m, oy_m, ex_m, ey_m, 0.5 * hole_width_m)
        self.ensure_tiles(tiles, distinct=True)
        self.generation += 1
        inv = 1.0 / self.cell_size_m
        sx, sy = self.tx0 * TILE_CELLS, self.ty0 * TILE_CELLS
        tiles_update(
            self.pool,
            self.index,
            self.tile_gen,
            self.generation,
            np.ascontiguousarray(ox_m * inv - sx),
            np.ascontiguousarray(oy_m * inv - sy),
            np.ascontiguousarray(ex_m * inv - sx),
            np.ascontiguousarray(ey_m * inv - sy),
            np.ascontiguousarray(is_hit),
            hole_half_px,
            int(quality),
            int(free_quality),
        )

    # --- views ------------------------------------------------------------------------------

    def known_cells(self) -> tuple[int, int, int, int] | None:
        """(ix0, iy0, ix1, iy1) world cells of the allocated tiles' bounding box (end exclusive),
        or None for an empty map."""
        if not self.tile_xy:
            return None
        xy = np.array(self.tile_xy)
        return (
            int(xy[:, 0].min()) * TILE_CELLS,
            int(xy[:, 1].min()) * TILE_CELLS,
            (int(xy[:, 0].max()) + 1) * TILE_CELLS,
            (int(xy[:, 1].max()) + 1) * TILE_CELLS,
        )

    def dense(self, ix0: int, iy0: int, width: int, height: int) -> Pool:
        """(height, width) values of world cells [ix0, ix0 + width) × [iy0, iy0 + height)."""
        out = np.empty((height, width), dtype=np.uint16)
        _gather(
            self.pool, self.index, ix0 - self.tx0 * TILE_CELLS, iy0 - self.ty0 * TILE_CELLS, out
        )
        return out

    def write_dense(self, ix0: int, iy0: int, values: Pool) -> None:
        """Set world cells [ix0, ix0 + W) × [iy0, iy0 + H) to `values` (H, W) uint16."""
        height, width = values.shape
        if height == 0 or width == 0:
            return
        tx = np.arange(ix0 >> TILE_SHIFT, ((ix0 + width - 1) >> TILE_SHIFT) + 1)
        ty = np.arange(iy0 >> TILE_SHIFT, ((iy0 + height - 1) >> TILE_SHIFT) + 1)
        grid_x, grid_y = np.meshgrid(tx, ty)
        self.ensure_tiles(np.stack([grid_x.ravel(), grid_y.ravel()], axis=1))
        self.generation += 1
        self.tile_gen[: self.tile_count] = self.generation
        _scatter(
            self.pool,
            self.index,
            ix0 - self.tx0 * TILE_CELLS,
            iy0 - self.ty0 * TILE_CELLS,
            np.ascontiguousarray(values, dtype=np.uint16),
        )

    def to_occupancy_grid(
        self,
        t_s: float = 0.0,
        factor: int = 1,
        include_m: tuple[float, float, float, float] | None = None,
    ) -> OccupancyGrid:
        """The known extent as one grid in the MBot int8 log-odds convention.

        Args:
            t_s: Time stamp, s.
            factor: Cells merged per side (the most obstacle-like of them is kept).
            include_m: (x0, y0, x1, y1) a box (m) the grid covers even where nothing is known
                yet (a minimum published extent), or None.
        """
        known = self.known_cells()
        boxes = [] if known is None else [known]
        if include_m is not None:
            inv = 1.0 / self.cell_size_m
            x0, y0, x1, y1 = include_m
            boxes.append(
                (
                    math.floor(x0 * inv),
                    math.floor(y0 * inv),
                    math.ceil(x1 * inv),
                    math.ceil(y1 * inv),
                )
            )
        if not boxes:
            boxes.append((0, 0, factor, factor))
        ix0 = min(b[0] for b in boxes)
        iy0 = min(b[1] for b in boxes)
        ix1 = max(b[2] for b in boxes)
        iy1 = max(b[3] for b in boxes)
        f = max(1, factor)
        width = -(-(ix1 - ix0) // f) * f
        height = -(-(iy1 - iy0) // f) * f
        values = self.dense(ix0, iy0, width, height)
        if f > 1:
            values = values.reshape(height // f, f, width // f, f).min(axis=(1, 3))
        cell = self.cell_size_m
        return OccupancyGrid(_LOG_ODDS[values], ix0 * cell, iy0 * cell, cell * f, t_s)

    def changed_since(self, generation: int) -> list[Tile]:
        """Every tile changed after `generation` (all of them if the map was cleared since).

        A listener keeps the highest `Tile.generation` it got (or `self.generation`) and asks
        with it next time; after a clear (e.g. a re-render from optimised poses) it should
        drop what it holds, which `cleared_since(generation)` tells.
        """
        fresh = np.flatnonzero(self.tile_gen[: self.tile_count] > generation)
        cell = self.cell_size_m
        side = TILE_CELLS * cell
        tiles = []
        for slot in fresh:
            tx, ty = self.tile_xy[slot]
            grid = OccupancyGrid(_LOG_ODDS[self.pool[slot]], tx * side, ty * side, cell, 0.0)
            tiles.append(Tile(tx, ty, grid, int(self.tile_gen[slot])))
        return tiles

    def cleared_since(self, generation: int) -> bool:
        """True if the map was cleared after `generation` (a listener must start afresh)."""
        return self._cleared_at > generation
