"""A recording with known content at every moment, for the replay tests.

The robot drives along x at 0.1 m/s for `seconds` in a 4 m x 3 m room: odometry and truth
(1 m further, the sim's world frame) at 50 Hz, SLAM pose and LIDAR at 8 Hz (the room's walls
seen from the odometry pose), a map at 0.5, 1.5, 2.5 ... s (map k marks rows 0 ... k
occupied: each moment's map differs),
wheel telemetry at 50 Hz, SLAM status each second, and a velocity command each second (which
a replay must never send); optionally a loop closure that corrects the SLAM poses. Log
time = T0_US + message time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from botlab import channels as ch
from botlab import codec
from botlab.codes import SlamMode
from botlab.messages import Path2D, SlamStatus, WheelTelemetry
from botlab.recording.eventlog import write_log
from botlab.types import LidarScan, OccupancyGrid, Pose2D, Twist2D

T0_US = 1_700_000_000_000_000
SPEED_M_S = 0.1
TRUTH_OFFSET_M = 1.0
BEAMS = 60
MAP_SHAPE = (20, 30)


def odometry_at(t_s: float) -> Pose2D:
    return Pose2D(SPEED_M_S * t_s, 0.0, 0.0, t_s)


ROOM_M = (-1.0, 3.0, -1.5, 1.5)
"""The room's walls: x from, x to, y from, y to (odometry frame), m."""


def thetas_rad() -> np.ndarray:
    return np.linspace(2 * np.pi / BEAMS, 2 * np.pi, BEAMS)


def room_ranges_m(x_m: float) -> np.ndarray:
    """The ranges from (x_m, 0) heading 0 to the room's walls, per beam."""
    x0, x1, y0, y1 = ROOM_M
    c, s = np.cos(thetas_rad()), np.sin(thetas_rad())
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (x1 - x_m) / c, np.where(c < 0, (x0 - x_m) / c, np.inf))
        ty = np.where(s > 0, y1 / s, np.where(s < 0, y0 / s, np.inf))
    return np.minimum(tx, ty)


def map_cells(k: int) -> np.ndarray:
    cells = np.full(MAP_SHAPE, -100, dtype=np.int8)
    cells[: k + 1, 0] = 120
    return cells


CORRECTION_RAD = 0.1
"""The heading a loop closure finds the drive had (`write_drive(corrected_at_s=...)`), rad."""


def corrected(pose: Pose2D) -> Pose2D:
    """A pose of the drive as the loop closure corrects it: turned by CORRECTION_RAD about the
    origin."""
    p = Pose2D(0.0, 0.0, CORRECTION_RAD).compose(pose)
    return Pose2D(p.x, p.y, p.theta, pose.t)


def write_drive(path: Path, seconds: float = 4.0, corrected_at_s: float | None = None) -> Path:
    """Write the drive; with `corrected_at_s` (a scan's time), SLAM closes a loop then: it
    sends SLAM_TRAJECTORY (keyframes every 0.5 s, `corrected`) after that scan's pose, and its
    poses from that scan on are corrected."""
    events: list[tuple[int, str, bytes]] = []

    def add(t_s: float, channel: str, data: bytes) -> None:
        events.append((T0_US + round(t_s * 1e6), channel, data))

    for i in range(round(seconds * 50) + 1):
        t = i / 50
        add(t, ch.MBOT_ODOMETRY, codec.POSE.encode(odometry_at(t)))
        truth = Pose2D(SPEED_M_S * t + TRUTH_OFFSET_M, 0.0, 0.0, t)
        add(t + 0.0001, ch.TRUE_POSE, codec.POSE.encode(truth))
        wheels = WheelTelemetry(t, (0.1, 0.1), (0.1 + 0.001 * i, 0.1), (0.3, 0.3), (0.0, 0.0))
        add(t + 0.0002, ch.WHEEL_TELEMETRY, codec.WHEEL_TELEMETRY.encode(wheels))
    for k in range(round(seconds * 8) + 1):
        t = k / 8
        ranges = room_ranges_m(SPEED_M_S * t)
        scan = LidarScan(t, ranges, thetas_rad(), np.full(BEAMS, t))
        add(t + 0.0003, ch.LIDAR, codec.SCAN.encode(scan))
        closed = corrected_at_s is not None and t >= corrected_at_s - 1e-9
        slam = corrected(odometry_at(t)) if closed else odometry_at(t)
        add(t + 0.0004, ch.SLAM_POSE, codec.POSE.encode(slam))
    if corrected_at_s is not None:
        keyframes = [corrected(odometry_at(0.5 * k)) for k in range(int(corrected_at_s / 0.5) + 1)]
        path2d = Path2D(tuple(keyframes), corrected_at_s)
        add(corrected_at_s + 0.0006, ch.SLAM_TRAJECTORY, codec.PATH.encode(path2d))
    for k in range(int(seconds)):
        t = k + 0.5
        grid = OccupancyGrid(map_cells(k), -0.5, -0.5, 0.05, t)
        add(t + 0.0005, ch.SLAM_MAP, codec.GRID.encode(grid))
        add(float(k), ch.SLAM_STATUS, codec.SLAM_STATUS.encode(SlamStatus(SlamMode.FULL_SLAM)))
        add(k + 0.01, ch.MBOT_VEL_CMD, codec.TWIST.encode(Twist2D(0.1, 0.0, float(k))))
    events.sort(key=lambda e: e[0])
    write_log(path, events)
    return path


def latest_scan_index(t_s: float) -> int:
    """Index of the last scan recorded at or before `t_s`."""
    return int((t_s - 0.0003) * 8 + 1e-9)


def latest_map_index(t_s: float) -> int | None:
    """Index of the last map recorded at or before `t_s` (None: none yet)."""
    k = int(t_s - 0.5 - 0.0005 + 1e-9) if t_s >= 0.5005 else None
    return k
