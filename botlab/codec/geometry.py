"""Poses, twists, paths, scans and grids (`botlab.types`, `botlab.messages.Path2D`)."""

from __future__ import annotations

import struct

import numpy as np

from botlab.codec.core import US_PER_S, Codec, mirror, register, s_to_us, us_to_s
from botlab.messages import Path2D
from botlab.types import LidarScan, OccupancyGrid, Pose2D, Twist2D
from lcmtypes import lidar_t, occupancy_grid_t, path2D_t, pose2D_t, twist2D_t


def pose_to_lcm(pose: Pose2D) -> pose2D_t:
    msg = pose2D_t()
    msg.utime = s_to_us(pose.t)
    msg.x, msg.y, msg.theta = pose.x, pose.y, pose.theta
    return msg


def pose_from_lcm(msg: pose2D_t) -> Pose2D:
    return Pose2D(float(msg.x), float(msg.y), float(msg.theta), us_to_s(msg.utime))


def twist_to_lcm(twist: Twist2D) -> twist2D_t:
    msg = twist2D_t()
    msg.utime = s_to_us(twist.t)
    msg.vx, msg.vy, msg.wz = twist.vx, twist.vy, twist.wz
    return msg


def twist_from_lcm(msg: twist2D_t) -> Twist2D:
    return Twist2D(float(msg.vx), float(msg.wz), us_to_s(msg.utime), float(msg.vy))


def scan_to_lcm(scan: LidarScan) -> lidar_t:
    msg = lidar_t()
    n = len(scan)
    msg.utime = s_to_us(scan.t)
    msg.num_ranges = n
    msg.ranges = scan.ranges_m.astype(float).tolist()
    msg.thetas = scan.thetas_rad.astype(float).tolist()
    msg.times = np.round(scan.times_s * US_PER_S).astype(np.int64).tolist()
    intensities = scan.intensities if len(scan.intensities) == n else np.zeros(n)
    msg.intensities = intensities.astype(float).tolist()
    return msg


def scan_from_lcm(msg: lidar_t) -> LidarScan:
    n = int(msg.num_ranges)
    return LidarScan(
        t=us_to_s(msg.utime),
        ranges_m=np.asarray(msg.ranges, dtype=np.float64).reshape(n),
        thetas_rad=np.asarray(msg.thetas, dtype=np.float64).reshape(n),
        times_s=np.asarray(msg.times, dtype=np.float64).reshape(n) / US_PER_S,
        intensities=np.asarray(msg.intensities, dtype=np.float64).reshape(n),
    )


def grid_to_lcm(grid: OccupancyGrid) -> occupancy_grid_t:
    msg = occupancy_grid_t()
    msg.utime = s_to_us(grid.t)
    msg.origin_x, msg.origin_y = grid.origin_x_m, grid.origin_y_m
    msg.meters_per_cell = grid.cell_size_m
    msg.width, msg.height = grid.width, grid.height
    msg.num_cells = grid.width * grid.height
    msg.cells = np.ascontiguousarray(grid.cells, dtype=np.int8).ravel().tolist()
    return msg


def grid_from_lcm(msg: occupancy_grid_t) -> OccupancyGrid:
    width, height = int(msg.width), int(msg.height)
    _check_grid_shape(width, height, int(msg.num_cells))
    origin_x, origin_y, cell = float(msg.origin_x), float(msg.origin_y), float(msg.meters_per_cell)
    _check_grid_frame(origin_x, origin_y, cell)
    cells = np.asarray(msg.cells, dtype=np.int8).reshape(height, width)
    return OccupancyGrid(cells, origin_x, origin_y, cell, us_to_s(msg.utime))


def _check_grid_shape(width: int, height: int, num_cells: int) -> None:
    if width < 0 or height < 0 or width * height != num_cells:
        raise ValueError(f"grid {width}x{height} does not hold {num_cells} cells")


def _check_grid_frame(origin_x: float, origin_y: float, cell_size: float) -> None:
    if not (np.isfinite([origin_x, origin_y, cell_size]).all() and cell_size > 0):
        raise ValueError("grid origin or cell size is not a finite positive number")


_GRID_HEAD = struct.Struct(">qfffiii")


def grid_from_bytes(data: bytes) -> OccupancyGrid:
    """`grid_from_lcm(occupancy_grid_t.decode(data))` with one `np.frombuffer` for the cells.

    lcm-gen's Python unpacks the cells one by one (about 50 ms for an 800 × 800 map, on the LCM
    thread, while scans wait). The cells are a read-only view of `data`.
    """
    if data[:8] != occupancy_grid_t._get_packed_fingerprint():
        raise ValueError("not an occupancy_grid_t (fingerprint differs)")
    head_end = 8 + _GRID_HEAD.size
    if len(data) < head_end:
        raise ValueError("truncated occupancy_grid_t header")
    utime, ox, oy, cell, width, height, num = _GRID_HEAD.unpack_from(data, 8)
    _check_grid_shape(width, height, num)
    if len(data) != head_end + num:
        raise ValueError(f"occupancy_grid_t of {num} cells has {len(data) - head_end} bytes")
    _check_grid_frame(ox, oy, cell)
    cells = np.frombuffer(data, dtype=np.int8, count=num, offset=head_end)
    return OccupancyGrid(
        cells.reshape(height, width), float(ox), float(oy), float(cell), us_to_s(utime)
    )


POSE = register(Codec(pose2D_t, Pose2D, pose_to_lcm, pose_from_lcm))
TWIST = register(Codec(twist2D_t, Twist2D, twist_to_lcm, twist_from_lcm))
SCAN = register(Codec(lidar_t, LidarScan, scan_to_lcm, scan_from_lcm))
PATH = mirror(path2D_t, Path2D, renames={"poses": "path"})
GRID = register(
    Codec(occupancy_grid_t, OccupancyGrid, grid_to_lcm, grid_from_lcm, fast_decode=grid_from_bytes)
)
