"""Ray casting on a boolean occupancy grid: an exact grid traversal (Amanatides & Woo, 1987).

"A Fast Voxel Traversal Algorithm for Ray Tracing", Eurographics 1987. Each ray visits the cells it
crosses in order and stops at the first solid one (or outside the grid, which is solid too).
Compiled with numba; `cast_rays_python` is the same walk in plain Python (baseline and reference).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@numba.njit(cache=True, nogil=True)
def cast_rays(
    solid: npt.NDArray[np.uint8],
    origin_x_m: float,
    origin_y_m: float,
    resolution_m: float,
    xs_m: FloatArray,
    ys_m: FloatArray,
    angles_rad: FloatArray,
    max_range_m: float,
) -> FloatArray:  # pragma: no cover - compiled
    """Distance from each ray's start to the first solid cell.

    Args:
        solid: (H, W) uint8, nonzero = solid; row 0 = lowest y.
        origin_x_m: World x of the corner of cell (0, 0), m.
        origin_y_m: World y of the corner of cell (0, 0), m.
        resolution_m: Cell side, m.
        xs_m: (N,) ray start x, m.
        ys_m: (N,) ray start y, m.
        angles_rad: (N,) ray direction in the world frame, rad.
        max_range_m: Rays that hit nothing within this range return inf.

    Returns:
        (N,) ranges, m: 0 for a ray starting inside a solid cell, inf for no hit within range.
    """
    height, width = solid.shape
    n = xs_m.shape[0]
    out = np.empty(n)
    max_t = max_range_m / resolution_m
    for k in range(n):
        gx = (xs_m[k] - origin_x_m) / resolution_m
        gy = (ys_m[k] - origin_y_m) / resolution_m
        cx = int(np.floor(gx))
        cy = int(np.floor(gy))
        if cx < 0 or cy < 0 or cx >= width or cy >= height or solid[cy, cx] != 0:
            out[k] = 0.0
            continue
        dx = math.cos(angles_rad[k])
        dy = math.sin(angles_rad[k])
        if dx > 0.0:
            step_x, t_max_x, t_delta_x = 1, (cx + 1 - gx) / dx, 1.0 / dx
        elif dx < 0.0:
            step_x, t_max_x, t_delta_x = -1, (gx - cx) / -dx, -1.0 / dx
        else:
            step_x, t_max_x, t_delta_x = 0, np.inf, np.inf
        if dy > 0.0:
            step_y, t_max_y, t_delta_y = 1, (cy + 1 - gy) / dy, 1.0 / dy
        elif dy < 0.0:
            step_y, t_max_y, t_delta_y = -1, (gy - cy) / -dy, -1.0 / dy
        else:
            step_y, t_max_y, t_delta_y = 0, np.inf, np.inf
        result = np.inf
        while True:
            if t_max_x < t_max_y:
                t = t_max_x
                cx += step_x
                t_max_x += t_delta_x
            else:
                t = t_max_y
                cy += step_y
                t_max_y += t_delta_y
            if t > max_t:
                break
            if cx < 0 or cy < 0 or cx >= width or cy >= height or solid[cy, cx] != 0:
                result = t * resolution_m
                break
        out[k] = result
    return out


def cast_rays_python(
    solid: npt.NDArray[np.uint8],
    origin_x_m: float,
    origin_y_m: float,
    resolution_m: float,
    xs_m: FloatArray,
    ys_m: FloatArray,
    angles_rad: FloatArray,
    max_range_m: float,
) -> FloatArray:
    """`cast_rays` without numba (same arguments and result), for benchmarks and tests."""
    fn = cast_rays.py_func
    result: FloatArray = fn(
        solid, origin_x_m, origin_y_m, resolution_m, xs_m, ys_m, angles_rad, max_range_m
    )
    return result
