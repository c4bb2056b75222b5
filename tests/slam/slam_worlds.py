"""Small segment worlds for graph-SLAM tests: a long corridor, a corridor loop, two identical
corridors; a drive along waypoints with a lidar and drifting odometry (no physics)."""

from __future__ import annotations

import itertools
import math

import numpy as np
from slam_synthetic import SyntheticRun, cast

from botlab.types import LidarScan, Pose2D


def box(x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float, float, float]]:
    """The four sides of an axis-aligned box."""
    return [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]


def corridor(
    x0: float, x1: float, y: float, width: float, pitch: float = 2.0
) -> list[tuple[float, float, float, float]]:
    """A corridor along x with alcoves (doors) every `pitch` m on alternating sides."""
    half = width / 2
    segments = []
    xs = np.arange(x0, x1, pitch)
    for k, a in enumerate(xs):
        b = min(a + pitch, x1)
        door = a + 0.6 * (b - a)
        for side, sign in ((y - half, -1.0), (y + half, 1.0)):
            if (k % 2 == 0) == (sign > 0):
                segments += [(a, side, door - 0.4, side), (door + 0.4, side, b, side)]
                deep = side + sign * 0.5
                segments += [
                    (door - 0.4, side, door - 0.4, deep),
                    (door - 0.4, deep, door + 0.4, deep),
                    (door + 0.4, deep, door + 0.4, side),
                ]
            else:
                segments.append((a, side, b, side))
    return segments


def segments_array(parts: list[tuple[float, float, float, float]]) -> np.ndarray:
    return np.array(parts, dtype=np.float64)


def loop_world() -> np.ndarray:
    """A 14 m x 8 m corridor ring, 1.6 m wide, with pillars and niches at irregular spacing
    (so that no stretch of it looks like another)."""
    outer = box(-1.0, -1.0, 13.0, 7.0)
    inner = box(0.6, 0.6, 11.4, 5.4)
    rng = np.random.default_rng(7)
    features = []
    along = 0.0
    perimeter = [
        ((0.6, 0.6), (11.4, 0.6)),
        ((11.4, 0.6), (11.4, 5.4)),
        ((11.4, 5.4), (0.6, 5.4)),
        ((0.6, 5.4), (0.6, 0.6)),
    ]
    for (ax, ay), (bx, by) in perimeter:
        length = math.hypot(bx - ax, by - ay)
        along = float(rng.uniform(0.5, 1.5))
        while along < length - 0.5:
            f = along / length
            cx, cy = ax + f * (bx - ax), ay + f * (by - ay)
            size = float(rng.uniform(0.15, 0.35))
            features += box(cx - size / 2, cy - size / 2, cx + size / 2, cy + size / 2)
            along += float(rng.uniform(1.2, 2.8))
    return segments_array(outer + inner + features)


def scan_at(
    segments: np.ndarray,
    pose: Pose2D,
    *,
    beams: int = 360,
    fov_rad: float = 2 * math.pi,
    max_range_m: float = 6.0,
    noise_m: float = 0.0,
    rng: np.random.Generator | None = None,
) -> LidarScan:
    """A scan from a standing robot (all beams at pose.t)."""
    if fov_rad >= 2 * math.pi - 1e-9:
        thetas = np.linspace(0.0, 2 * math.pi, beams, endpoint=False)
    else:
        thetas = np.linspace(-fov_rad / 2, fov_rad / 2, beams)
    ranges = cast(
        segments, np.full(beams, pose.x), np.full(beams, pose.y), thetas + pose.theta, max_range_m
    )
    if noise_m > 0 and rng is not None:
        hit = ranges > 0
        ranges[hit] += rng.normal(0.0, noise_m, int(hit.sum()))
    return LidarScan(pose.t, ranges, thetas, np.full(beams, pose.t))


def drive(
    segments: np.ndarray,
    waypoints: list[tuple[float, float]],
    *,
    speed_m_s: float = 0.5,
    rate_hz: float = 8.0,
    beams: int = 360,
    fov_rad: float = 2 * math.pi,
    max_range_m: float = 6.0,
    odom_scale_error: float = 0.03,
    odom_heading_drift: float = 0.03,
    noise_m: float = 0.005,
    seed: int = 1,
) -> SyntheticRun:
    """Drive the waypoints at `speed_m_s` (turning on the spot at each), scanning at `rate_hz`.

    Odometry has a distance scale error and a heading drift per metre (rad/m).
    """
    rng = np.random.default_rng(seed)
    step = speed_m_s / rate_hz
    truth: list[Pose2D] = []
    heading = math.atan2(waypoints[1][1] - waypoints[0][1], waypoints[1][0] - waypoints[0][0])
    x, y = waypoints[0]
    t = 0.0
    for (ax, ay), (bx, by) in itertools.pairwise(waypoints):
        target = math.atan2(by - ay, bx - ax)
        turn = math.remainder(target - heading, math.tau)
        for k in range(1, max(1, int(abs(turn) / 0.15)) + 1):
            t += 1.0 / rate_hz
            truth.append(Pose2D(x, y, heading + turn * k / max(1, int(abs(turn) / 0.15)), t))
        heading = target
        n = max(1, round(math.hypot(bx - ax, by - ay) / step))
        for k in range(1, n + 1):
            t += 1.0 / rate_hz
            truth.append(Pose2D(ax + (bx - ax) * k / n, ay + (by - ay) * k / n, heading, t))
        x, y = bx, by
    odometry = [truth[0]]
    for a, b in itertools.pairwise(truth):
        delta = b.relative_to(a)
        dist = math.hypot(delta.x, delta.y)
        noisy = Pose2D(
            delta.x * (1 + odom_scale_error),
            delta.y * (1 + odom_scale_error),
            delta.theta + odom_heading_drift * dist,
        )
        odometry.append(Pose2D(*_xyz(odometry[-1].compose(noisy)), b.t))
    scans = [
        scan_at(
            segments,
            p,
            beams=beams,
            fov_rad=fov_rad,
            max_range_m=max_range_m,
            noise_m=noise_m,
            rng=rng,
        )
        for p in truth
    ]
    return SyntheticRun(scans, odometry, truth)


def _xyz(pose: Pose2D) -> tuple[float, float, float]:
    return pose.x, pose.y, pose.theta


def aliased_ring(length_m: float = 24.0, width_m: float = 4.0, period_m: float = 4.0) -> np.ndarray:
    """A corridor ring (1.6 m wide, centre lines y = -0.2 and y = width_m + 0.2) whose south
    corridor has pillars on both walls repeating every `period_m` (a stretch of it looks like
    the stretch one period on); the other three corridors are plain (with a short lidar a scan
    matcher follows the odometry along them). Walls off the cell boundaries."""
    parts = box(-1.0, -1.0, length_m + 1.0, width_m + 1.0)
    parts += box(0.6, 0.6, length_m - 0.6, width_m - 0.6)
    for x in np.arange(2.0, length_m - 1.0, period_m):
        parts += box(x, -1.0, x + 0.3, -0.75) + box(x + 1.0, 0.35, x + 1.3, 0.6)
    return segments_array(parts) + 0.011
