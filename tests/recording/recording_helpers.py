"""Small logs with known content, for the recording tests."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from botlab import channels as ch
from botlab import codec
from botlab.codec import grid_to_lcm, pose_to_lcm, scan_to_lcm, twist_to_lcm
from botlab.codes import MotionKind, SlamMode
from botlab.messages import MotionCommand, SlamStatus
from botlab.recording.eventlog import write_log
from botlab.types import LidarScan, OccupancyGrid, Pose2D, Twist2D

T0_US = 1_700_000_000_000_000
"""Log time of the first event."""
BEAMS = 90


def scan_at(t_s: float, k: int) -> LidarScan:
    thetas = np.linspace(2 * math.pi / BEAMS, 2 * math.pi, BEAMS)
    ranges = 1.0 + 0.01 * k + 0.1 * np.sin(thetas)
    ranges[::7] = 0.0  # no return
    return LidarScan(
        t=t_s,
        ranges_m=ranges,
        thetas_rad=thetas,
        times_s=t_s - 0.125 + np.arange(BEAMS) * 0.125 / BEAMS,
        intensities=np.full(BEAMS, 40.0 + k),
    )


def grid_at(t_s: float, k: int) -> OccupancyGrid:
    cells = np.zeros((30, 40), dtype=np.int8)
    cells[: k + 1, :] = -127
    cells[5, 3 + k] = 127
    cells[6, 7] = 50
    return OccupancyGrid(cells, -1.0, -0.5, 0.05, t_s)


def drive_log(path: Path, *, seconds: float = 4.0) -> list[tuple[int, str, bytes]]:
    """A robot driving along x: odometry and truth at 50 Hz, SLAM pose and LIDAR at 8 Hz, a map
    each second, a velocity command and a motion command every 0.5 s. Log time = message time
    (sim time 0 at T0_US). Returns the events written."""
    events: list[tuple[int, str, bytes]] = []
    steps = round(seconds * 200)
    for i in range(steps):
        t_us = T0_US + i * 5000
        t_s = i * 0.005
        if i % 4 == 0:
            odom = Pose2D(0.2 * t_s, 0.01 * t_s, 0.02 * t_s, t_s)
            events.append((t_us, ch.MBOT_ODOMETRY, pose_to_lcm(odom).encode()))
            truth = Pose2D(0.2 * t_s + 0.5, 0.0, 0.0, t_s)
            events.append((t_us, ch.TRUE_POSE, pose_to_lcm(truth).encode()))
        if i % 25 == 0:
            k = i // 25
            events.append((t_us, ch.LIDAR, scan_to_lcm(scan_at(t_s, k)).encode()))
            slam = Pose2D(0.2 * t_s, 0.0, 0.0, t_s)
            events.append((t_us + 1000, ch.SLAM_POSE, pose_to_lcm(slam).encode()))
        if i % 200 == 100:
            events.append((t_us, ch.SLAM_MAP, grid_to_lcm(grid_at(t_s, i // 200)).encode()))
        if i % 200 == 0:
            status = SlamStatus(SlamMode.FULL_SLAM, "maze.yaml", t_s)
            events.append((t_us, ch.SLAM_STATUS, codec.SLAM_STATUS.encode(status)))
        if i % 100 == 0:
            events.append((t_us, ch.MBOT_VEL_CMD, twist_to_lcm(Twist2D(0.2, 0.0, t_s)).encode()))
            motion = MotionCommand.of(MotionKind.FORWARD, 0.5, speed=0.2, id=i, t=t_s)
            events.append((t_us, ch.MOTION_CMD, codec.MOTION_CMD.encode(motion)))
    events.sort(key=lambda e: e[0])
    write_log(path, events)
    return events


ROOM_HALF_X_M, ROOM_HALF_Y_M = 2.5, 1.5
DAT_M_PER_TICK = 2 * math.pi * 0.077 / 2000
DAT_LASER_OFFSET_M = 0.145


def box_ranges(x_m: float, y_m: float, heading_rad: float, angles_rad: np.ndarray) -> np.ndarray:
    """Ranges from (x, y) to the walls of the box room, one per beam angle (robot frame)."""
    directions = heading_rad + angles_rad
    dx, dy = np.cos(directions), np.sin(directions)
    with np.errstate(divide="ignore"):
        tx = np.where(dx > 0, (ROOM_HALF_X_M - x_m) / dx, (-ROOM_HALF_X_M - x_m) / dx)
        ty = np.where(dy > 0, (ROOM_HALF_Y_M - y_m) / dy, (-ROOM_HALF_Y_M - y_m) / dy)
    return np.minimum(np.abs(tx), np.abs(ty))


def write_box_dat(path: Path, *, scans: int = 25, speed_m_s: float = 0.3) -> Path:
    """A BreezySLAM .dat log (ranges in mm) of a straight drive along x in the box room."""
    from server.slam.logs import dat_beam_angles

    angles = dat_beam_angles()
    times_s = 0.1 * np.arange(scans)
    xs_m = -1.0 + speed_m_s * times_s
    ranges_mm = np.rint(
        1000 * np.stack([box_ranges(x + DAT_LASER_OFFSET_M, 0, 0, angles) for x in xs_m])
    )
    ranges_mm[ranges_mm > 4000] = 0  # out of the sensor's reach: no return
    ticks = np.rint(speed_m_s * times_s / DAT_M_PER_TICK).astype(int)
    stamps_us = 1_000_000 + np.rint(times_s * 1e6).astype(int)
    path.write_text(
        "".join(
            f"{stamp} 0 {tick} {tick} {' '.join(['0'] * 20)} {' '.join(map(str, row))} 0\n"
            for stamp, tick, row in zip(stamps_us, ticks, ranges_mm.astype(int), strict=True)
        )
    )
    return path
