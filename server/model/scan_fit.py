"""How well a LIDAR scan fits a map at a pose: the check of a pose estimate before it is taken.

The fit is the share of the scan's returns that end on a wall of the map (within
`tolerance_m` of an occupied cell); a return that ends anywhere else (free space, unknown
space, off the grid) is a miss: at the right pose the walls the scan sees are on the map that
scans like it built. A pose
estimate whose fit is much lower than the fit at the current estimate is most likely wrong (a
heading 160° off fits a few per cent of the returns where the current one fits most): the
dashboard asks before it takes it. Pure: arrays and dataclasses in, numbers out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from botlab.types import LidarScan, OccupancyGrid, Pose2D

DEFAULT_TOLERANCE_M = 0.1
"""How far from an occupied cell a return may end and count as on a wall, m."""
MIN_RETURNS = 20
"""Fewer returns than this: no verdict (too little to judge by)."""
MUCH_WORSE_DROP = 0.25
"""A new pose's fit this much below the current one's (a share, 0..1) is much worse."""
MIN_RANGE_M = 0.05
"""Shorter returns are not returns (the MBot convention: 0 is none)."""


@dataclass(frozen=True)
class PoseFit:
    """The scan's fit at a proposed pose beside its fit at the current estimate.

    Attributes:
        new_fit: Share of the scan's returns that end on a wall at the proposed pose, 0..1
            (None: no verdict: no map, no scan, or too few returns).
        current_fit: The same at the current estimate (None: as above, or no current pose).
        returns: Returns counted at the proposed pose.
        much_worse: The proposed pose fits much worse than the current one (ask first).
    """

    new_fit: float | None
    current_fit: float | None
    returns: int
    much_worse: bool


def scan_fit(
    grid: OccupancyGrid,
    scan: LidarScan,
    pose: Pose2D,
    *,
    tolerance_m: float = DEFAULT_TOLERANCE_M,
    occupied_above: int = 0,
) -> tuple[float | None, int]:
    """The scan's fit at `pose` on `grid`, and how many returns it was judged on.

    Args:
        grid: The map (log-odds, MBot convention: above `occupied_above` is a wall, 0 unknown).
        scan: Ranges (N,) m and beam angles (N,) rad in the robot frame.
        pose: Where the robot is said to be, map frame.
        tolerance_m: How far from a wall a return may end, m.
        occupied_above: Log-odds above which a cell is a wall.

    Returns:
        (fit 0..1, or None with fewer than MIN_RETURNS returns; the returns counted).
    """
    ranges = np.asarray(scan.ranges_m, dtype=np.float64)
    thetas = np.asarray(scan.thetas_rad, dtype=np.float64)
    ok = np.isfinite(ranges) & np.isfinite(thetas) & (ranges > MIN_RANGE_M)
    angles = pose.theta + thetas[ok]
    xs = pose.x + ranges[ok] * np.cos(angles)
    ys = pose.y + ranges[ok] * np.sin(angles)
    cols = np.floor((xs - grid.origin_x_m) / grid.cell_size_m).astype(np.int64)
    rows = np.floor((ys - grid.origin_y_m) / grid.cell_size_m).astype(np.int64)
    inside = (rows >= 0) & (rows < grid.height) & (cols >= 0) & (cols < grid.width)
    rows, cols = rows[inside], cols[inside]
    near = _near_walls(
        np.asarray(grid.cells), occupied_above, math.ceil(tolerance_m / grid.cell_size_m)
    )
    count = int(np.count_nonzero(ok))
    if count < MIN_RETURNS:
        return None, count
    # a return that ends off a wall (in free space, in unknown space, off the grid) is a miss:
    # at the right pose the walls the scan sees are on the map it builds
    hits = int(np.count_nonzero(near[rows, cols]))
    return hits / count, count


def pose_fit(
    grid: OccupancyGrid | None,
    scan: LidarScan | None,
    current: Pose2D | None,
    proposed: Pose2D,
    *,
    tolerance_m: float = DEFAULT_TOLERANCE_M,
) -> PoseFit:
    """The proposed pose's fit beside the current one's, and whether it is much worse."""
    if grid is None or scan is None:
        return PoseFit(None, None, 0, much_worse=False)
    new, count = scan_fit(grid, scan, proposed, tolerance_m=tolerance_m)
    old = None if current is None else scan_fit(grid, scan, current, tolerance_m=tolerance_m)[0]
    worse = new is not None and old is not None and new < old - MUCH_WORSE_DROP
    return PoseFit(new, old, count, much_worse=worse)


def _near_walls(
    cells: npt.NDArray[np.int8], occupied_above: int, radius_cells: int
) -> npt.NDArray[np.bool_]:
    """(H, W) bool: cells within `radius_cells` (a square) of a wall."""
    walls = cells > np.int8(occupied_above)
    near = walls.copy()
    h, w = walls.shape
    for dr in range(-radius_cells, radius_cells + 1):
        for dc in range(-radius_cells, radius_cells + 1):
            if dr == 0 and dc == 0:
                continue
            src = walls[max(0, -dr) : h - max(0, dr), max(0, -dc) : w - max(0, dc)]
            near[max(0, dr) : h - max(0, -dr), max(0, dc) : w - max(0, -dc)] |= src
    return near
