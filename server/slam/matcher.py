"""Scan-to-map matching over a search window: branch-and-bound correlative search, then a fit.

The correlative search (Olson 2009; branch and bound as in Hess et al., "Real-time loop closure
in 2D LIDAR SLAM", ICRA 2016) scores every pose of a window on a grid of cells × angular steps
and returns the best exactly, without scoring most of them: the score of a pose is the sum of
the map values under its hits (lower is better, as in CoreSLAM), and for a block of 2^k × 2^k
translations the sum over hits of the *minimum* value in each hit's block is a lower bound, so
whole blocks are skipped once a pose scores below their bound. The minima come from
precomputed grids (`min_pyramid`). The result is then refined off the grid by Gauss-Newton
(`tiles.tiles_refine`).

Pure: numpy and numba, arrays in and out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from server.slam.grid import FREE, UNKNOWN
from server.slam.jit import kernel
from server.slam.tiles import (
    TILE_CELLS,
    TiledMap,
    tiles_occupied_fraction,
    tiles_refine,
    tiles_score,
)

FloatArray = npt.NDArray[np.float64]
Pyramid = npt.NDArray[np.uint16]

REFINE_ITERATIONS = 12
ANGLE_STEP_RANGE_M = 9.0
"""Range at which the grid search's heading step moves a hit by one cell, m."""
FIT_PRIOR_PER_CELL = 0.002
"""Default prior of the fit: a one-cell shift costs as much as 0.2 % of a free cell's squared
value per hit (a well-placed wall moves the fit by far more; a plain corridor does not)."""
FIT_PRIOR_PER_RAD = 6.0
"""Default prior of the fit on heading: 1° costs about as much as a one-cell shift."""


@dataclass(frozen=True)
class Window:
    """A search window around a predicted pose.

    Attributes:
        xy_m: Half side of the translation window, m.
        theta_rad: Half width of the heading window, rad.
    """

    xy_m: float
    theta_rad: float


@dataclass(frozen=True)
class Match:
    """A scan matched to a map.

    Attributes:
        x_m, y_m, theta_rad: The pose found (map frame).
        score: Mean map value under the hits, of FREE (0 every hit on a wall … 1 all free).
        hit_ratio: Share of the hits on cells the map believes occupied.
        ambiguity: Best score of a pose farther than `AMBIGUITY_DISTANCE_CELLS` from the
            result, minus the result's score, in the same units (small: another place fits
            nearly as well; None when not computed).
        grid_score: The grid search's best mean value under the (thinned) hits, of FREE
            (inf: no pose under `search`'s `max_grid_score`; None: no grid search).
    """

    x_m: float
    y_m: float
    theta_rad: float
    score: float
    hit_ratio: float
    ambiguity: float | None = None
    grid_score: float | None = None


def min_pyramid(values: Pyramid, levels: int) -> Pyramid:
    """(levels + 1, H, W) grids: level k holds the minimum over [x, x + 2^k) × [y, y + 2^k).

    Cells past the edge count as UNKNOWN.
    """
    pyramid = np.empty((levels + 1, *values.shape), dtype=np.uint16)
    pyramid[0] = values
    height, width = values.shape
    for k in range(1, levels + 1):
        half = 1 << (k - 1)
        prev = pyramid[k - 1]
        step = np.full_like(prev, UNKNOWN)
        step[:, : width - half] = np.minimum(prev[:, : width - half], prev[:, half:])
        step[:, width - half :] = np.minimum(prev[:, width - half :], UNKNOWN)
        out = np.full_like(prev, UNKNOWN)
        out[: height - half] = np.minimum(step[: height - half], step[half:])
        out[height - half :] = np.minimum(step[height - half :], UNKNOWN)
        pyramid[k] = out
    return pyramid


@kernel()
def _block_score(
    level: Pyramid,
    base_x: npt.NDArray[np.int64],
    base_y: npt.NDArray[np.int64],
    i: int,
    j: int,
    size: int,
    prior: float,
) -> float:
    """Lower bound of the score over translations [i, i + size) × [j, j + size): the map part
    from the min-pooled level, plus the prior at the block's point nearest the centre."""
    height, width = level.shape
    ni = 0 if i <= 0 < i + size else min(abs(i), abs(i + size - 1))
    nj = 0 if j <= 0 < j + size else min(abs(j), abs(j + size - 1))
    total = prior * (ni * ni + nj * nj)
    for h in range(base_x.shape[0]):
        x = base_x[h] + i
        y = base_y[h] + j
        if 0 <= x < width and 0 <= y < height:
            total += level[y, x]
        else:
            total += UNKNOWN
    return float(total)


@kernel(
    "Tuple((f8, f8, f8, f8, f8))"
    "(u2[:, :, ::1], f8[::1], f8[::1], f8, f8, f8, i8, i8, f8, i8, f8, f8, f8)"
)
def bnb_search(
    pyramid: Pyramid,
    hit_x_px: FloatArray,
    hit_y_px: FloatArray,
    x_px: float,
    y_px: float,
    theta_rad: float,
    window_px: int,
    angle_steps: int,
    angle_step_rad: float,
    exclude_px: int,
    prior: float,
    max_per_hit: float,
    prior_per_step: float,
) -> tuple[float, float, float, float, float]:
    """Best pose of the window (exact on its grid), and the best one away from it.

    Args:
        pyramid: `min_pyramid` of the map window, (L + 1, H, W).
        hit_x_px, hit_y_px: (N,) hits in the robot frame, pixels.
        x_px, y_px, theta_rad: Window centre (pixels of the pyramid, rad).
        window_px: Translations from -window_px to +window_px cells on each axis.
        angle_steps: Headings theta ± k·angle_step_rad, k = 0 … angle_steps.
        angle_step_rad: Heading step, rad.
        exclude_px: After the search, the best pose farther than this (cells, any heading)
            from the result is searched too (for the ambiguity test); 0 skips it.
        prior: Cost of a translation by one cell from the centre, squared, in score units
            (as Cartographer's real-time matcher weighs its delta: it breaks the tie along
            a plain corridor in favour of the prediction).
        max_per_hit: Only poses scoring at most this (mean value per hit, prior included)
            are of interest: a block whose bound is above it is pruned at its level, however
            coarse (Cartographer's minimum score of its global search); inf: none.
        prior_per_step: Cost of a heading k steps from `theta_rad`: this times k squared,
            in score units (Cartographer's rotation delta cost; 0: none).

    Returns:
        (x_px, y_px, theta, mean value per hit of the best pose, same for the best pose
        farther than `exclude_px`; inf if none or skipped). With no pose at most
        `max_per_hit`: the centre and inf.
    """
    levels = pyramid.shape[0] - 1
    n_angles = 2 * angle_steps + 1
    n = hit_x_px.shape[0]
    base_x = np.empty((n_angles, n), dtype=np.int64)
    base_y = np.empty((n_angles, n), dtype=np.int64)
    turn_cost = np.empty(n_angles)
    for a in range(n_angles):
        turn_cost[a] = prior_per_step * (a - angle_steps) * (a - angle_steps)
        t = theta_rad + (a - angle_steps) * angle_step_rad
        c = math.cos(t)
        s = math.sin(t)
        for h in range(n):
            base_x[a, h] = int(np.floor(x_px + c * hit_x_px[h] - s * hit_y_px[h]))
            base_y[a, h] = int(np.floor(y_px + s * hit_x_px[h] + c * hit_y_px[h]))
    best = np.inf
    best_a = angle_steps
    best_i = 0
    best_j = 0
    second = np.inf
    ceiling = max_per_hit * n if max_per_hit < np.inf else np.inf
    for rnd in range(2 if exclude_px > 0 else 1):
        if rnd == 1 and best == np.inf:
            break
        cap = 4096
        st_level = np.empty(cap, dtype=np.int64)
        st_a = np.empty(cap, dtype=np.int64)
        st_i = np.empty(cap, dtype=np.int64)
        st_j = np.empty(cap, dtype=np.int64)
        st_bound = np.empty(cap)
        top = 0
        size = 1 << levels
        # Roots: blocks of the top level, pushed worst first so the best is popped first.
        roots_a = []
        roots_i = []
        roots_j = []
        roots_b = []
        for a in range(n_angles):
            i = -window_px
            while i <= window_px:
                j = -window_px
                while j <= window_px:
                    roots_a.append(a)
                    roots_i.append(i)
                    roots_j.append(j)
                    roots_b.append(
                        _block_score(pyramid[levels], base_x[a], base_y[a], i, j, size, prior)
                        + turn_cost[a]
                    )
                    j += size
                i += size
        order = np.argsort(-np.array(roots_b))
        for k in order:
            if top >= cap:
                cap *= 2
                st_level = np.concatenate((st_level, np.empty(cap - top, np.int64)))
                st_a = np.concatenate((st_a, np.empty(cap - top, np.int64)))
                st_i = np.concatenate((st_i, np.empty(cap - top, np.int64)))
                st_j = np.concatenate((st_j, np.empty(cap - top, np.int64)))
                st_bound = np.concatenate((st_bound, np.empty(cap - top)))
            st_level[top] = levels
            st_a[top] = roots_a[k]
            st_i[top] = roots_i[k]
            st_j[top] = roots_j[k]
            st_bound[top] = roots_b[k]
            top += 1
        limit = ceiling
        while top > 0:
            top -= 1
            level = st_level[top]
            a = st_a[top]
            i = st_i[top]
            j = st_j[top]
            bound = st_bound[top]
            if bound >= limit:
                continue
            if rnd == 1:
                # The second round skips blocks lying wholly near the best pose.
                last = (1 << level) - 1
                if (
                    i >= best_i - exclude_px
                    and i + last <= best_i + exclude_px
                    and j >= best_j - exclude_px
                    and j + last <= best_j + exclude_px
                ):
                    continue
            if level == 0:
                limit = bound
                if rnd == 0:
                    best = bound
                    best_a = a
                    best_i = i
                    best_j = j
                else:
                    second = bound
                continue
            half = 1 << (level - 1)
            child_b = np.empty(4)
            child_i = np.empty(4, dtype=np.int64)
            child_j = np.empty(4, dtype=np.int64)
            count = 0
            for di in range(2):
                for dj in range(2):
                    ci = i + di * half
                    cj = j + dj * half
                    if ci > window_px or cj > window_px:
                        continue
                    child_i[count] = ci
                    child_j[count] = cj
                    child_b[count] = (
                        _block_score(pyramid[level - 1], base_x[a], base_y[a], ci, cj, half, prior)
                        + turn_cost[a]
                    )
                    count += 1
            ranks = np.argsort(-child_b[:count])
            if top + count >= cap:
                cap *= 2
                st_level = np.concatenate((st_level, np.empty(cap - top, np.int64)))
                st_a = np.concatenate((st_a, np.empty(cap - top, np.int64)))
                st_i = np.concatenate((st_i, np.empty(cap - top, np.int64)))
                st_j = np.concatenate((st_j, np.empty(cap - top, np.int64)))
                st_bound = np.concatenate((st_bound, np.empty(cap - top)))
            for r in ranks:
                if child_b[r] < limit:
                    st_level[top] = level - 1
                    st_a[top] = a
                    st_i[top] = child_i[r]
                    st_j[top] = child_j[r]
                    st_bound[top] = child_b[r]
                    top += 1
    t = theta_rad + (best_a - angle_steps) * angle_step_rad
    per_hit = 1.0 / max(n, 1)
    return x_px + best_i, y_px + best_j, t, best * per_hit, second * per_hit


def thin_hits(x_m: FloatArray, y_m: FloatArray, cell_m: float) -> tuple[FloatArray, FloatArray]:
    """One hit per `cell_m` square (the first of each), to bound the cost of a search."""
    if x_m.size == 0:
        return x_m, y_m
    keys = np.floor(x_m / cell_m).astype(np.int64) * 1_000_003 + np.floor(y_m / cell_m).astype(
        np.int64
    )
    _, first = np.unique(keys, return_index=True)
    first.sort()
    return x_m[first], y_m[first]


def angle_step_for(max_range_m: float, cell_m: float) -> float:
    """Heading step at which the farthest hit moves about one cell (Hess et al. 2016)."""
    d = max(max_range_m, 2.0 * cell_m)
    return math.acos(max(-1.0, 1.0 - cell_m * cell_m / (2.0 * d * d)))


def search(
    target: TiledMap,
    hits_x_m: FloatArray,
    hits_y_m: FloatArray,
    start: tuple[float, float, float],
    window: Window,
    *,
    ambiguity_m: float = 0.0,
    max_levels: int = 6,
    refine: bool = True,
    occupied_threshold: int,
    grid_range_m: float = 12.0,
    refine_reach_m: float = 0.05,
    prior_at_edge: float = 0.0,
    fit_prior_per_cell: float = FIT_PRIOR_PER_CELL,
    fit_prior_per_rad: float = FIT_PRIOR_PER_RAD,
    angle_step_range_m: float = ANGLE_STEP_RANGE_M,
    max_grid_score: float = math.inf,
    wall_band: tuple[float, float] | None = None,
    turn_prior_at_edge: float = 0.0,
) -> Match:
    """Match hits (robot frame, m) to `target` within `window` around `start` (x, y, theta).

    A window smaller than a cell skips the grid search: the fit starts from `start`.

    Args:
        target: The map to match against.
        hits_x_m, hits_y_m: (N,) hits in the robot frame, m.
        start: Predicted pose (x m, y m, theta rad), map frame.
        window: Search window.
        ambiguity_m: If > 0, also find the best pose farther than this from the result.
        max_levels: Pyramid levels at most.
        refine: Fit off the grid after the search.
        occupied_threshold: Map value below which a cell counts as occupied for `hit_ratio`.
        grid_range_m: The grid search uses the hits this close (or the nearer half of them,
            if farther); the fit uses all, m.
        refine_reach_m: The fit moves the position at most this far (at least one cell), m.
        prior_at_edge: Cost per hit, of FREE, of a translation to the window's edge (grows
            with the square of the distance from `start`); 0: none.
        fit_prior_per_cell: The fit's prior towards its start: cost of one cell, squared, in
            mean squared value (of FREE) per hit.
        fit_prior_per_rad: The same for one radian of heading.
        angle_step_range_m: The heading grid's step moves a hit this far away by about one
            cell (smaller: a coarser heading grid, for a first pass over a wide window), m.
        max_grid_score: The grid search looks only for poses whose mean value under the
            hits (of FREE, never-seen cells as free, prior included) is at most this, and
            prunes the rest at the coarsest level it can (`Match.grid_score` is inf when none
            is); inf: no bound.
        wall_band: (lo, hi), of FREE: the grid search scores a cell at or below lo as a
            wall, at or above hi as free, linearly between (a wall seen once scores as one
            seen often: without it a scan slides towards the most-seen walls); None: the
            map's values as they are.
        turn_prior_at_edge: Cost per hit, of FREE, of a heading at the window's edge (grows
            with the square of the turn from `start`); 0: none.
    """
    cell = target.cell_size_m
    inv = 1.0 / cell
    x, y, theta = start
    hx = np.ascontiguousarray(hits_x_m * inv)
    hy = np.ascontiguousarray(hits_y_m * inv)
    second = grid_best = math.inf
    window_px = math.ceil(window.xy_m * inv)
    searched = window_px >= 1 or window.theta_rad > 0.0
    if searched:
        distance = np.hypot(hits_x_m, hits_y_m)
        near = distance <= max(grid_range_m, float(np.median(distance)) if distance.size else 0)
        gx, gy = np.ascontiguousarray(hx[near]), np.ascontiguousarray(hy[near])
        far = float(np.max(distance[near])) if gx.size else 1.0
        # The heading grid is set for hits at most ANGLE_STEP_RANGE_M away: farther ones may
        # move by a cell or two between steps, which the fit that follows takes up.
        step = angle_step_for(min(far, angle_step_range_m), cell)
        steps = math.ceil(window.theta_rad / step)
        levels = 0
        while (1 << (levels + 1)) <= 2 * window_px and levels < max_levels:
            levels += 1
        reach = math.ceil(far * inv) + window_px + 2
        cx, cy = int(np.floor(x * inv)), int(np.floor(y * inv))
        ix0, iy0 = cx - reach, cy - reach
        side = 2 * reach + 1 + (1 << levels)
        values = target.dense(ix0, iy0, side, side)
        # Never-seen cells score as free in the grid search: else a wrong pose that puts hits
        # off the known map beats the right one whose hits partly fall on free cells.
        values[values == UNKNOWN] = FREE
        if wall_band is not None:
            lo, hi = wall_band[0] * FREE, wall_band[1] * FREE
            band = np.clip((values.astype(np.float64) - lo) * (FREE / (hi - lo)), 0.0, FREE)
            values = band.astype(np.uint16)
        pyramid = min_pyramid(values, levels)
        bx, by, theta, grid_best, second = bnb_search(
            pyramid,
            gx,
            gy,
            x * inv - ix0,
            y * inv - iy0,
            theta,
            window_px,
            steps,
            step,
            math.ceil(ambiguity_m * inv) if ambiguity_m > 0 else 0,
            prior_at_edge * FREE * gx.size / max(window_px, 1) ** 2,
            max_grid_score * FREE,
            turn_prior_at_edge * FREE * gx.size / max(steps, 1) ** 2,
        )
        x, y = (bx + ix0) * cell, (by + iy0) * cell
    px, py = target.to_index_px(x, y)
    if refine:
        px, py, theta, score = tiles_refine(
            target.pool,
            target.index,
            hx,
            hy,
            px,
            py,
            theta,
            REFINE_ITERATIONS,
            2.0,
            max(1.0, refine_reach_m * inv),
            fit_prior_per_cell,
            fit_prior_per_rad,
        )
    else:
        score = tiles_score(target.pool, target.index, hx, hy, px, py, theta)
    ratio = tiles_occupied_fraction(
        target.pool, target.index, hx, hy, px, py, theta, occupied_threshold
    )
    wx, wy = target.index_px_to_world(px, py)
    ambiguity = None if ambiguity_m <= 0 else float((second - grid_best) / 65535.0)
    grid_score = float(grid_best / FREE) if searched else None
    return Match(wx, wy, float(theta), float(score), float(ratio), ambiguity, grid_score)


__all__ = [
    "TILE_CELLS",
    "Match",
    "Window",
    "angle_step_for",
    "bnb_search",
    "min_pyramid",
    "search",
    "thin_hits",
]
