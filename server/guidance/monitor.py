"""Collision monitor: the last look at the LIDAR before a command goes out.

The path is planned on the SLAM map, and the map lags the LIDAR: a wall the planner took for
unknown (and so free) space shows up in the scans first, then in the map (published at 1 Hz),
then in the C-space and in a new path. At 0.3 m/s that is tens of centimetres, more on a busy
machine. The monitor closes the gap the way Nav2's collision monitor does in its "approach"
mode: it sweeps the robot's footprint along the arc the command would drive, finds how far the
robot can go before it would touch a recent LIDAR point, and caps the speed so that the robot
can still stop short of it (`safe_speed`). When the sweep is blocked the command keeps only
its turn: the footprint is a disc, so turning in place never touches anything.

The points are kept in the odometry frame (`ObstacleMemory`), each beam placed with the
odometry pose at its own time, so they stay put while the robot moves between scans and still
count once they are closer than the LIDAR's minimum range (where it sees nothing).

Pure: arrays and dataclasses in and out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from botlab.types import Pose2D, Twist2D
from server.guidance.config import MonitorConfig

FloatArray = npt.NDArray[np.float64]

APPROACH_M = 0.005
"""Inside the margin, the motion may bring the robot at most this much closer to anything
than it is (LIDAR noise is about 4 mm), and never closer than this to the footprint, m."""
APPROACH_SLOPE = 0.1
"""Inside the margin, closing in on the nearest obstacle at more than this (about 6°) is
blocked."""
PROBE_M = 0.01
"""How far along the arc the closing-in is judged, m."""


def _empty() -> FloatArray:
    return np.zeros((0, 2))


@dataclass(frozen=True)
class ObstacleMemory:
    """Recent LIDAR returns, in the odometry frame.

    Attributes:
        points: (N, 2) x, y of the returns, m.
        times_s: (N,) when each was last seen (the scan's time), s.
    """

    points: FloatArray = field(default_factory=_empty)
    times_s: FloatArray = field(default_factory=lambda: np.zeros(0))

    def add(
        self, points: FloatArray, t_s: float, sensor: Pose2D, cfg: MonitorConfig
    ) -> ObstacleMemory:
        """This memory with a new scan's returns.

        Old returns are forgotten after `cfg.memory_s`, except those the LIDAR cannot see
        again: closer to the sensor than its minimum range.

        Args:
            points: (N, 2) the scan's returns in the odometry frame, m.
            t_s: The scan's time, s.
            sensor: The sensor's pose (odometry frame) at the end of the scan.
            cfg: Monitor settings.
        """
        old = self.points
        if len(old):
            near = np.hypot(old[:, 0] - sensor.x, old[:, 1] - sensor.y)
            blind = near < cfg.lidar_min_range_m
            keep = (t_s - self.times_s <= cfg.memory_s) | blind
            old, old_t = old[keep], self.times_s[keep]
        else:
            old_t = self.times_s
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        times_s = np.concatenate([old_t, np.full(len(pts), t_s)])
        return ObstacleMemory(np.vstack([old, pts]), times_s)

    def in_body(self, pose: Pose2D, within_m: float) -> FloatArray:
        """(M, 2) the remembered points within `within_m` of `pose`, in its body frame, m."""
        if not len(self.points):
            return _empty()
        dx, dy = self.points[:, 0] - pose.x, self.points[:, 1] - pose.y
        near = dx * dx + dy * dy <= within_m * within_m
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        dx, dy = dx[near], dy[near]
        return np.column_stack([c * dx + s * dy, -s * dx + c * dy])


def scan_points(
    ranges_m: FloatArray,
    thetas_rad: FloatArray,
    beam_poses: FloatArray,
    cfg: MonitorConfig,
) -> FloatArray:
    """The returns of one scan as points in the odometry frame.

    Args:
        ranges_m: (N,) ranges, m; 0 (no return) and non-finite values are skipped.
        thetas_rad: (N,) beam angles in the robot frame, rad, CCW from straight ahead.
        beam_poses: (N, 3) the robot's odometry pose x, y, theta at each beam's time.
        cfg: Monitor settings (the sensor's mounting).

    Returns:
        (M, 2) x, y of the returns, m.
    """
    r = np.asarray(ranges_m, dtype=np.float64)
    a = np.asarray(thetas_rad, dtype=np.float64)
    ok = np.isfinite(r) & np.isfinite(a) & (r > 0.0) & np.all(np.isfinite(beam_poses), axis=1)
    r, a, p = r[ok], a[ok], beam_poses[ok]
    bx = cfg.lidar_mount_x_m + r * np.cos(a)
    by = cfg.lidar_mount_y_m + r * np.sin(a)
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    return np.column_stack([p[:, 0] + c * bx - s * by, p[:, 1] + s * bx + c * by])


def free_distance_m(points: FloatArray, vx: float, wz: float, radius_m: float) -> float:
    """How far the robot can drive along the arc of (vx, wz) before a disc of `radius_m`
    around its centre reaches one of `points`, m (inf if none within half a turn, or ever on a
    straight line).

    A point already inside the disc blocks (0) if the motion brings the robot closer to it;
    one beside it or left behind does not.

    Args:
        points: (N, 2) obstacle points in the robot's body frame, m.
        vx: Forward speed, m/s (its sign is the direction of travel; 0: nothing to sweep).
        wz: Turn rate, rad/s.
        radius_m: Radius of the swept disc, m.
    """
    s = contact_arcs_m(points, vx, wz, radius_m)
    return float(s.min()) if len(s) else math.inf


def contact_arcs_m(points: FloatArray, vx: float, wz: float, radius_m: float) -> FloatArray:
    """(N,) for each point, the arc length driven when the disc first reaches it, m (inf: it
    never does; see `free_distance_m`)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if vx == 0.0:
        return np.full(len(pts), math.inf)
    x, y = pts[:, 0], pts[:, 1]
    if vx < 0.0:  # reversing along an arc is driving forward along its mirror image in x
        x = -x
    curvature = wz / vx
    if abs(curvature) < 1e-6:
        return _straight(x, y, radius_m)
    return _arc(x, y, curvature, radius_m)


def _straight(x: FloatArray, y: FloatArray, radius_m: float) -> FloatArray:
    band = (np.abs(y) < radius_m) & (x > 0.0)
    half = np.sqrt(np.maximum(radius_m**2 - y**2, 0.0))
    return np.where(band, np.maximum(x - half, 0.0), math.inf)


def _arc(x: FloatArray, y: FloatArray, curvature: float, radius_m: float) -> FloatArray:
    r_c = 1.0 / abs(curvature)
    cy = 1.0 / curvature  # the centre of the turn is at (0, cy)
    rho = np.maximum(np.hypot(x, y - cy), 1e-12)
    # angle travelled around the centre (in the direction of travel) to face the point
    side = math.copysign(1.0, curvature)
    start = math.atan2(-cy, 0.0)
    delta = np.mod(side * (np.arctan2(y - cy, x) - start), 2.0 * math.pi)
    cos_half = np.clip((rho**2 + r_c**2 - radius_m**2) / (2.0 * rho * r_c), -1.0, 1.0)
    first = delta - np.arccos(cos_half)  # the angle travelled when the disc reaches the point
    reach = (np.abs(rho - r_c) < radius_m) & (delta > 1e-9) & (first <= math.pi)
    s: FloatArray = np.where(reach, np.maximum(first, 0.0) * r_c, math.inf)
    return s


def sweep_free_m(points: FloatArray, cmd: Twist2D, cfg: MonitorConfig) -> float:
    """Free distance along the arc of `cmd` for the footprint grown by the collision margin, m.

    It counts only if the motion would bring the footprint within `cfg.min_clearance_m` of a
    point: a wall the robot drives along inside the margin (a path that starts near it) does
    not stop it. A robot already inside that margin may not close in on the nearest obstacle
    (faster than `APPROACH_SLOPE`; below `APPROACH_M` from the footprint, not at all) and may
    come no closer to anything than `APPROACH_M` less than it is now, nor closer than
    `APPROACH_M` to the footprint: along or away from a wall, not into it. Points within half
    the footprint's radius are returns from the robot itself.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    near = np.hypot(pts[:, 0], pts[:, 1])
    outside = near > 0.5 * cfg.footprint_radius_m
    pts, near = pts[outside], near[outside]
    if not len(pts) or cmd.vx == 0.0:
        return math.inf
    c0 = float(near.min())
    hard_m = cfg.footprint_radius_m + cfg.min_clearance_m
    floor_m = cfg.footprint_radius_m + APPROACH_M
    if c0 < hard_m:
        slope = APPROACH_SLOPE if c0 >= floor_m else 0.0
        if _clearance_after(pts, cmd, PROBE_M) < c0 - slope * PROBE_M - 1e-9:
            return 0.0
    closer_m = c0 - APPROACH_M if c0 < floor_m else max(c0 - APPROACH_M, floor_m)
    if math.isinf(free_distance_m(pts, cmd.vx, cmd.wz, min(hard_m, closer_m))):
        return math.inf
    soft_m = cfg.footprint_radius_m + cfg.collision_margin_m
    return free_distance_m(pts, cmd.vx, cmd.wz, min(soft_m, closer_m))


def _clearance_after(points: FloatArray, cmd: Twist2D, s_m: float) -> float:
    """Distance from the robot's centre to the nearest point after driving `s_m` along the arc
    of `cmd`, m."""
    k = cmd.wz / cmd.vx
    a = k * s_m
    x, y = (s_m, 0.0) if abs(k) < 1e-6 else (math.sin(a) / k, (1.0 - math.cos(a)) / k)
    x = x if cmd.vx > 0.0 else -x  # reversing: the mirror image (see `free_distance_m`)
    return float(np.hypot(points[:, 0] - x, points[:, 1] - y).min())


def safe_speed(free_m: float, cfg: MonitorConfig) -> float:
    """The fastest speed from which the robot can still stop within `free_m`, m/s: the distance
    covered in `cfg.latency_s` plus the braking distance at `cfg.decel_m_s2` fits in it."""
    if not free_m > 0.0:
        return 0.0
    if math.isinf(free_m):
        return math.inf
    a, lag = cfg.decel_m_s2, cfg.latency_s
    return a * (-lag + math.sqrt(lag * lag + 2.0 * free_m / a))


@dataclass(frozen=True)
class Guarded:
    """A command after the monitor.

    Attributes:
        cmd: The command to send.
        free_m: Free distance along the command's arc, m (inf when nothing is in the way or
            the command does not translate).
        blocked: The sweep is blocked (less than `cfg.blocked_distance_m` free): the robot
            only turns.
    """

    cmd: Twist2D
    free_m: float = math.inf
    blocked: bool = False


def guard(cmd: Twist2D, points: FloatArray | None, cfg: MonitorConfig) -> Guarded:
    """Cap the command's speed by the free distance along its arc (same arc, slower); when the
    sweep is blocked, keep only the turn.

    Args:
        cmd: The tracker's command.
        points: (N, 2) obstacle points in the body frame now, m; None: no LIDAR (unchanged).
        cfg: Monitor settings.
    """
    if points is None or cmd.vx == 0.0 or not cfg.enabled:
        return Guarded(cmd)
    free_m = sweep_free_m(points, cmd, cfg)
    if free_m < cfg.blocked_distance_m:
        return Guarded(replace(cmd, vx=0.0), free_m, blocked=True)
    allowed = safe_speed(free_m - cfg.blocked_distance_m, cfg)
    if abs(cmd.vx) <= allowed:
        return Guarded(cmd, free_m)
    scale = allowed / abs(cmd.vx)
    return Guarded(replace(cmd, vx=cmd.vx * scale, wz=cmd.wz * scale), free_m)
