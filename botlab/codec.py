"""The one place LCM messages become plain dataclasses and back (µs ↔ s at this boundary)."""

from __future__ import annotations

import numpy as np

from botlab.types import LidarScan, OccupancyGrid, PlanCode, PlannerStatus, Pose2D, Twist2D
from lcmtypes import (
    lidar_t,
    motion_cmd_t,
    occupancy_grid_t,
    path2D_t,
    planner_status_t,
    pose2D_t,
    twist2D_t,
)

US_PER_S = 1_000_000


def s_to_us(t_s: float) -> int:
    """Seconds to integer microseconds."""
    return round(t_s * US_PER_S)


def us_to_s(t_us: int) -> float:
    """Integer microseconds to seconds."""
    return t_us / US_PER_S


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
    msg.vx, msg.vy, msg.wz = twist.vx, 0.0, twist.wz
    return msg


def twist_from_lcm(msg: twist2D_t) -> Twist2D:
    return Twist2D(float(msg.vx), float(msg.wz), us_to_s(msg.utime))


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
    intensities = np.asarray(msg.intensities, dtype=np.float64)
    return LidarScan(
        t=us_to_s(msg.utime),
        ranges_m=np.asarray(msg.ranges, dtype=np.float64).reshape(n),
        thetas_rad=np.asarray(msg.thetas, dtype=np.float64).reshape(n),
        times_s=np.asarray(msg.times, dtype=np.float64).reshape(n) / US_PER_S,
        intensities=intensities.reshape(n) if intensities.size == n else np.zeros(n),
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
    if width < 0 or height < 0 or width * height != int(msg.num_cells):
        raise ValueError(f"grid {width}x{height} does not hold {msg.num_cells} cells")
    cells = np.asarray(msg.cells, dtype=np.int8).reshape(height, width)
    return OccupancyGrid(
        cells,
        float(msg.origin_x),
        float(msg.origin_y),
        float(msg.meters_per_cell),
        us_to_s(msg.utime),
    )


def path_to_lcm(poses: list[Pose2D], t_s: float) -> path2D_t:
    msg = path2D_t()
    msg.utime = s_to_us(t_s)
    msg.path = [pose_to_lcm(p) for p in poses]
    msg.path_length = len(msg.path)
    return msg


def path_from_lcm(msg: path2D_t) -> list[Pose2D]:
    return [pose_from_lcm(p) for p in msg.path]


def planner_status_to_lcm(status: PlannerStatus) -> planner_status_t:
    msg = planner_status_t()
    msg.utime = s_to_us(status.t)
    msg.result = int(status.result)
    msg.goal = pose_to_lcm(status.goal)
    msg.num_waypoints = status.num_waypoints
    msg.path_length_m = status.path_length_m
    msg.plan_time_ms = status.plan_time_ms
    msg.replans = status.replans
    msg.message = status.message
    return msg


def planner_status_from_lcm(msg: planner_status_t) -> PlannerStatus:
    return PlannerStatus(
        result=PlanCode(int(msg.result)),
        goal=pose_from_lcm(msg.goal),
        num_waypoints=int(msg.num_waypoints),
        path_length_m=float(msg.path_length_m),
        plan_time_ms=float(msg.plan_time_ms),
        replans=int(msg.replans),
        message=str(msg.message),
        t=us_to_s(msg.utime),
    )


def motion_cmd_to_lcm(
    command_id: int,
    kind: int,
    amount: float = 0.0,
    *,
    speed: float = 0.0,
    tolerance: float = 0.0,
    t_s: float = 0.0,
) -> motion_cmd_t:
    """A MOTION_CMD: `amount` is metres for FORWARD, radians for TURN, unused for STOP."""
    msg = motion_cmd_t()
    msg.utime = s_to_us(t_s)
    msg.id, msg.kind = command_id, kind
    msg.distance_m = float(amount) if kind == motion_cmd_t.FORWARD else 0.0
    msg.angle_rad = float(amount) if kind == motion_cmd_t.TURN else 0.0
    msg.speed, msg.tolerance = abs(float(speed)), abs(float(tolerance))
    return msg
