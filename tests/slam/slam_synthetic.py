"""A synthetic room for SLAM tests: segments, an exact ray caster, a driven loop, noisy odometry."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from botlab.types import LidarScan, Pose2D

# A 6 m x 4 m room with two boxes and a pillar, as wall segments (x0, y0, x1, y1), m.
ROOM_SEGMENTS = np.array(
    [
        (-3.0, -2.0, 3.0, -2.0),
        (3.0, -2.0, 3.0, 2.0),
        (3.0, 2.0, -3.0, 2.0),
        (-3.0, 2.0, -3.0, -2.0),
        (-1.5, 0.6, -0.9, 0.6),
        (-0.9, 0.6, -0.9, 1.2),
        (-0.9, 1.2, -1.5, 1.2),
        (-1.5, 1.2, -1.5, 0.6),
        (1.0, -1.2, 1.8, -1.2),
        (1.8, -1.2, 1.8, -0.9),
        (1.8, -0.9, 1.0, -0.9),
        (1.0, -0.9, 1.0, -1.2),
        (0.2, 1.0, 0.4, 1.0),
        (0.4, 1.0, 0.4, 1.2),
        (0.4, 1.2, 0.2, 1.2),
        (0.2, 1.2, 0.2, 1.0),
    ]
)


def cast(
    segments: np.ndarray, xs: np.ndarray, ys: np.ndarray, angles: np.ndarray, max_range: float
) -> np.ndarray:
    """Ranges from (xs, ys) along world `angles` to the nearest segment (0 beyond max_range).

    All arrays are (N,); each ray has its own origin (a moving lidar).
    """
    x, y = np.asarray(xs, float)[:, None], np.asarray(ys, float)[:, None]
    dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
    x0, y0, x1, y1 = (segments[:, k][None, :] for k in range(4))
    ex, ey = x1 - x0, y1 - y0
    denom = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((x0 - x) * ey - (y0 - y) * ex) / denom
        u = ((x0 - x) * dy - (y0 - y) * dx) / denom
    valid = (np.abs(denom) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    dist = np.where(valid, t, np.inf).min(axis=1)
    return np.where(dist <= max_range, dist, 0.0)


@dataclass(frozen=True)
class SyntheticRun:
    """Scans with odometry and truth along a loop in the room."""

    scans: list[LidarScan]
    odometry: list[Pose2D]
    truth: list[Pose2D]


def loop_truth(t: float) -> Pose2D:
    """A rounded loop around the room's centre: 0.25 m/s, turning at the ends."""
    period = 40.0
    phase = 2 * math.pi * t / period
    x = 1.6 * math.sin(phase)
    y = -0.3 + 0.9 * math.sin(phase) * math.cos(phase)
    dxdt = 1.6 * math.cos(phase)
    dydt = 0.9 * math.cos(2 * phase)
    return Pose2D(x, y, math.atan2(dydt, dxdt), t)


def make_run(
    *,
    duration_s: float = 20.0,
    rate_hz: float = 8.0,
    beams: int = 360,
    seed: int = 1,
    range_noise_m: float = 0.005,
    odom_scale_error: float = 0.03,
    odom_heading_drift: float = 0.02,
) -> SyntheticRun:
    """A drive with a spinning lidar (per-beam times) and odometry that drifts.

    Odometry integrates the true motion with a scale error on distance and an extra heading
    rate proportional to distance (rad per m), so it drifts as wheel odometry does.
    """
    rng = np.random.default_rng(seed)
    period = 1.0 / rate_hz
    thetas = np.linspace(0.0, 2 * math.pi, beams, endpoint=False) + 2 * math.pi / beams
    scans, odometry, truth = [], [], []
    odom = loop_truth(0.0)
    previous = odom
    steps_per_scan = 10
    t = 0.0
    while t < duration_s:
        t_end = t + period
        beam_t = t + (np.arange(beams) + 1) * period / beams
        poses = [loop_truth(float(tk)) for tk in beam_t]
        xs = np.array([p.x for p in poses])
        ys = np.array([p.y for p in poses])
        headings = np.array([p.theta for p in poses])
        ranges = cast(ROOM_SEGMENTS, xs, ys, headings + thetas, 6.0)
        hit = ranges > 0
        ranges[hit] += rng.normal(0.0, range_noise_m, hit.sum())
        for j in range(1, steps_per_scan + 1):
            current = loop_truth(t + j * period / steps_per_scan)
            delta = current.relative_to(previous)
            dist = math.hypot(delta.x, delta.y)
            noisy = Pose2D(
                delta.x * (1 + odom_scale_error),
                delta.y * (1 + odom_scale_error),
                delta.theta + odom_heading_drift * dist,
            )
            odom = odom.compose(noisy)
            previous = current
        scans.append(LidarScan(t_end, ranges, thetas.copy(), beam_t))
        odometry.append(Pose2D(odom.x, odom.y, odom.theta, t_end))
        truth.append(loop_truth(t_end))
        t = t_end
    return SyntheticRun(scans, odometry, truth)


def static_scan(x: float, y: float, theta: float, t: float, beams: int = 360) -> LidarScan:
    """A noise-free scan from a standing robot."""
    thetas = np.linspace(0.0, 2 * math.pi, beams, endpoint=False)
    ranges = cast(ROOM_SEGMENTS, np.full(beams, x), np.full(beams, y), thetas + theta, 6.0)
    return LidarScan(t, ranges, thetas, np.full(beams, t))


def corridor_ring(
    length_m: float, width_m: float, step_m: float = 0.25, laps: int = 2
) -> list[Pose2D]:
    """True keyframe poses every `step_m` around a `length_m` x `width_m` ring, `laps` times."""
    corners = [(0.0, 0.0), (length_m, 0.0), (length_m, width_m), (0.0, width_m)]
    poses: list[Pose2D] = []
    for _ in range(laps):
        for (ax, ay), (bx, by) in zip(corners, corners[1:] + corners[:1], strict=True):
            heading = math.atan2(by - ay, bx - ax)
            n = round(math.hypot(bx - ax, by - ay) / step_m)
            poses += [
                Pose2D(ax + (bx - ax) * k / n, ay + (by - ay) * k / n, heading) for k in range(n)
            ]
    return poses


def drifted(truth: list[Pose2D], scale: float, rad_per_m: float) -> list[Pose2D]:
    """A front end's chain along `truth`: steps `scale` times too long, heading drifting
    `rad_per_m` per metre."""
    out = [truth[0]]
    for a, b in itertools.pairwise(truth):
        d = b.relative_to(a)
        dist = math.hypot(d.x, d.y)
        out.append(out[-1].compose(Pose2D(d.x * scale, d.y * scale, d.theta + rad_per_m * dist)))
    return out


def xyt(poses: list[Pose2D]) -> np.ndarray:
    """Poses as an (n, 3) array of x, y, theta."""
    return np.array([[p.x, p.y, p.theta] for p in poses])
