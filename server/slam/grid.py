"""The CoreSLAM map: a square grid of 16-bit values and its two kernels.

Convention (CoreSLAM / BreezySLAM): low values are obstacles, high values free space, unknown
cells sit in the middle. Row 0 is the lowest y, column 0 the lowest x (the `OccupancyGrid`
layout). Kernels work in pixel units: a world point (x, y) is at pixel
((x - origin_x) / cell, (y - origin_y) / cell).

References: B. Steux, O. El Hamzaoui, "tinySLAM: a SLAM algorithm in less than 200 lines of
C code", ICARCV 2010 (map update with a hole-width profile, quality-weighted blending).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from botlab.types import OccupancyGrid
from server.slam.jit import kernel

OBSTACLE = 0
"""Map value of a certain obstacle."""
FREE = 65535
"""Map value of certain free space."""
UNKNOWN = 32768
"""Map value of a cell never observed."""
OCCUPIED_BELIEF = int(0.9 * UNKNOWN)
"""Cells below this value count as believed occupied when a match is judged."""

MapArray = npt.NDArray[np.uint16]

_LOG_ODDS: npt.NDArray[np.int8] = np.clip(
    np.rint((UNKNOWN - np.arange(FREE + 1, dtype=np.float64)) * (127.0 / UNKNOWN)), -127, 127
).astype(np.int8)
"""Map value → MBot int8 log-odds (-127 free … +127 occupied, 0 unknown), a lookup table."""


@dataclass
class CoreMap:
    """A CoreSLAM map and where it lies in the world.

    Attributes:
        values: (height, width) uint16; 0 obstacle, 65535 free, 32768 unknown.
        origin_x_m: World x of the corner of cell (0, 0), m.
        origin_y_m: World y of the corner of cell (0, 0), m.
        cell_size_m: Side of one cell, m.
    """

    values: MapArray
    origin_x_m: float
    origin_y_m: float
    cell_size_m: float

    @classmethod
    def blank(
        cls, size_pixels: int, size_m: float, center_x_m: float = 0.0, center_y_m: float = 0.0
    ) -> CoreMap:
        """An all-unknown square map of `size_pixels`² cells covering `size_m`² around a centre."""
        values = np.full((size_pixels, size_pixels), UNKNOWN, dtype=np.uint16)
        half = size_m / 2.0
        return cls(values, center_x_m - half, center_y_m - half, size_m / size_pixels)

    def to_pixels(self, x_m: float, y_m: float) -> tuple[float, float]:
        """A world point (m) in fractional map pixels (cell (0, 0) spans [0, 1)²)."""
        inv = 1.0 / self.cell_size_m
        return (x_m - self.origin_x_m) * inv, (y_m - self.origin_y_m) * inv

    def to_occupancy_grid(self, t_s: float = 0.0, factor: int = 1) -> OccupancyGrid:
        """The map in the MBot int8 log-odds convention: -127 free, +127 occupied, 0 unknown.

        Args:
            t_s: Time stamp, s.
            factor: Cells merged per side (2: half the resolution); a merged cell takes the
                most obstacle-like of its cells, so thin walls survive.
        """
        values = self.values
        if factor > 1:
            h, w = (values.shape[0] // factor) * factor, (values.shape[1] // factor) * factor
            values = values[:h:factor, :w:factor].copy()
            for dy in range(factor):
                for dx in range(factor):
                    np.minimum(values, self.values[dy:h:factor, dx:w:factor], out=values)
        cells = _LOG_ODDS[values]
        size = self.cell_size_m * max(1, factor)
        return OccupancyGrid(cells, self.origin_x_m, self.origin_y_m, size, t_s)

    @classmethod
    def from_occupancy_grid(cls, grid: OccupancyGrid) -> CoreMap:
        """The inverse of `to_occupancy_grid` (up to rounding)."""
        cells = grid.cells.astype(np.float64)
        values = np.clip(np.rint(UNKNOWN - cells * (UNKNOWN / 127.0)), 0, FREE).astype(np.uint16)
        return cls(values, grid.origin_x_m, grid.origin_y_m, grid.cell_size_m)

    def to_bytes(self) -> bytes:
        """BreezySLAM's 8-bit view, row-major from row 0: 0 obstacle … 255 free, ~127 unknown."""
        return (self.values >> 8).astype(np.uint8).tobytes()


@kernel()
def _trace_ray(
    values: MapArray,
    x0: float,
    y0: float,
    end_x: float,
    end_y: float,
    is_hit: bool,
    hole_half_px: float,
    weight: int,
    profile: bool,
) -> int:
    """Blend one ray into the map: its free part (profile=False) or its hit profile (True)."""
    height, width = values.shape
    dx = end_x - x0
    dy = end_y - y0
    hit_dist = np.sqrt(dx * dx + dy * dy)
    if hit_dist < 1e-9:
        return 0
    total = hit_dist + hole_half_px if is_hit else hit_dist
    scale = total / hit_dist
    steps = int(max(abs(dx * scale), abs(dy * scale))) + 1
    step_x = dx * scale / steps
    step_y = dy * scale / steps
    unit_x = dx / hit_dist
    unit_y = dy / hit_dist
    ramp_start = hit_dist - hole_half_px if is_hit else np.inf
    keep = 256 - weight
    updates = 0
    last_ix = -1
    last_iy = -1
    for k in range(steps + 1):
        ix = int(np.floor(x0 + k * step_x))
        iy = int(np.floor(y0 + k * step_y))
        if (ix == last_ix and iy == last_iy) or ix < 0 or iy < 0 or ix >= width or iy >= height:
            continue
        last_ix = ix
        last_iy = iy
        # Distance of the cell's centre along the ray (not of the sample point), so the
        # profile is not shifted by where the ray happens to enter each cell.
        d = (ix + 0.5 - x0) * unit_x + (iy + 0.5 - y0) * unit_y
        if d < ramp_start:
            if profile:
                continue
            target = float(FREE)
        elif not profile:
            break
        elif d <= hit_dist:
            target = FREE + (OBSTACLE - FREE) * min((d - ramp_start) / hole_half_px, 1.0)
        else:
            target = OBSTACLE + (FREE - OBSTACLE) * min((d - hit_dist) / hole_half_px, 1.0)
        values[iy, ix] = (keep * int(values[iy, ix]) + weight * int(target)) >> 8
        updates += 1
    return updates


@kernel("i8(u2[:, ::1], f8[::1], f8[::1], f8[::1], f8[::1], b1[::1], f8, i8, i8)")
def map_update(
    values: MapArray,
    origin_x_px: npt.NDArray[np.float64],
    origin_y_px: npt.NDArray[np.float64],
    end_x_px: npt.NDArray[np.float64],
    end_y_px: npt.NDArray[np.float64],
    is_hit: npt.NDArray[np.bool_],
    hole_half_px: float,
    quality: int,
    free_quality: int,
) -> int:
    """Integrate one scan into the map along every beam's ray.

    A hit ray is traced from its origin to `hole_half_px` past the hit: free space up to
    `hole_half_px` before it, then a linear dip to OBSTACLE at the hit and back towards FREE
    behind it. A no-return ray is free all the way to its end. Each cell moves towards its
    target by `quality`/256 of the difference.

    Args:
        values: (H, W) uint16 map, updated in place.
        origin_x_px, origin_y_px: (N,) ray origins (the lidar at the beam's time), pixels.
        end_x_px, end_y_px: (N,) hit points, or the end of a no-return ray, pixels.
        is_hit: (N,) True where the beam hit something.
        hole_half_px: Half the hole width, pixels (> 0).
        quality: Blending weight of hit rays, 1..255.
        free_quality: Blending weight of no-return rays, 0..255.

    Returns:
        The number of cell updates.
    """
    updates = 0
    # Two passes: every ray's free part first, then every hit's profile, so that the free part
    # of one beam never erodes the obstacle profile of another from the same scan (at grazing
    # incidence that erosion shifts each wall's minimum away from the robot and biases the pose).
    for phase in range(2):
        for i in range(origin_x_px.shape[0]):
            if phase == 1 and not is_hit[i]:
                continue
            weight = quality if is_hit[i] else free_quality
            if weight > 0:
                updates += _trace_ray(
                    values,
                    origin_x_px[i],
                    origin_y_px[i],
                    end_x_px[i],
                    end_y_px[i],
                    is_hit[i],
                    hole_half_px,
                    weight,
                    phase == 1,
                )
    return updates


@kernel("f8(u2[:, ::1], f8[::1], f8[::1], f8, f8, f8)")
def scan_score(
    values: MapArray,
    hit_x_px: npt.NDArray[np.float64],
    hit_y_px: npt.NDArray[np.float64],
    x_px: float,
    y_px: float,
    theta_rad: float,
) -> float:
    """Sum of the map values under the hits for a pose (lower is a better fit).

    Args:
        values: (H, W) uint16 map.
        hit_x_px, hit_y_px: (N,) hits in the robot frame at scan time, pixels.
        x_px, y_px: Robot position, map pixels.
        theta_rad: Robot heading, rad.

    Returns:
        The sum; a hit off the map counts as FREE.
    """
    height, width = values.shape
    c = np.cos(theta_rad)
    s = np.sin(theta_rad)
    total = 0
    for i in range(hit_x_px.shape[0]):
        px = x_px + c * hit_x_px[i] - s * hit_y_px[i]
        py = y_px + s * hit_x_px[i] + c * hit_y_px[i]
        # Truncation equals floor here: negative coordinates are off the map anyway.
        if 0.0 <= px < width and 0.0 <= py < height:
            total += values[int(py), int(px)]
        else:
            total += FREE
    return float(total)


@kernel("f8(u2[:, ::1], f8[::1], f8[::1], f8, f8, f8)")
def scan_score_bilinear(
    values: MapArray,
    hit_x_px: npt.NDArray[np.float64],
    hit_y_px: npt.NDArray[np.float64],
    x_px: float,
    y_px: float,
    theta_rad: float,
) -> float:
    """`scan_score` with the map interpolated bilinearly between cell centres.

    Smooth in the pose, so the search is not limited to whole cells (4 reads per hit).
    """
    height, width = values.shape
    c = np.cos(theta_rad)
    s = np.sin(theta_rad)
    total = 0.0
    for i in range(hit_x_px.shape[0]):
        fx = x_px + c * hit_x_px[i] - s * hit_y_px[i] - 0.5
        fy = y_px + s * hit_x_px[i] + c * hit_y_px[i] - 0.5
        ix = int(np.floor(fx))
        iy = int(np.floor(fy))
        if ix < 0 or iy < 0 or ix >= width - 1 or iy >= height - 1:
            total += FREE
            continue
        ax = fx - ix
        ay = fy - iy
        low = (1.0 - ax) * values[iy, ix] + ax * values[iy, ix + 1]
        high = (1.0 - ax) * values[iy + 1, ix] + ax * values[iy + 1, ix + 1]
        total += (1.0 - ay) * low + ay * high
    return total


@kernel("f8(u2[:, ::1], f8[::1], f8[::1], f8, f8, f8, i8)")
def occupied_fraction(
    values: MapArray,
    hit_x_px: npt.NDArray[np.float64],
    hit_y_px: npt.NDArray[np.float64],
    x_px: float,
    y_px: float,
    theta_rad: float,
    threshold: int,
) -> float:
    """Fraction of the hits that land on cells below `threshold` (believed occupied)."""
    height, width = values.shape
    n = hit_x_px.shape[0]
    if n == 0:
        return 0.0
    c = np.cos(theta_rad)
    s = np.sin(theta_rad)
    inside = 0
    for i in range(n):
        ix = int(np.floor(x_px + c * hit_x_px[i] - s * hit_y_px[i]))
        iy = int(np.floor(y_px + s * hit_x_px[i] + c * hit_y_px[i]))
        if 0 <= ix < width and 0 <= iy < height and values[iy, ix] < threshold:
            inside += 1
    return float(inside) / float(n)
