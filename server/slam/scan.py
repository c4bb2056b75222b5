"""From a `LidarScan` to the points the kernels use: beam selection and de-skewing.

A lidar turns while the robot moves, so each beam is taken from a slightly different pose.
Every beam is moved into the robot frame at the scan time `scan.t` with the robot's body
velocity (constant over one sweep): the beam at time t_i was taken from the pose
exp((t_i - t) · ξ) relative to the pose at t, where ξ = (vx, vy, ω) is the body twist.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from botlab.pose_timeline import PoseTimeline
from botlab.types import LidarScan, Pose2D
from server.slam.config import SlamConfig

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class BodyTwist:
    """Body-frame velocity: vx, vy m/s, omega rad/s."""

    vx: float = 0.0
    vy: float = 0.0
    omega: float = 0.0


@dataclass(frozen=True)
class PreparedScan:
    """The usable beams of one scan, in the robot frame at the scan time (metres).

    Attributes:
        origin_x, origin_y: (N,) where the lidar was when it took each beam.
        end_x, end_y: (N,) the hit, or the end of a no-return ray traced as free.
        is_hit: (N,) True for real hits (these are scored and drawn as obstacles).
        dropped: Beams dropped (NaN, out of range, no return that is not traced).
    """

    origin_x: FloatArray
    origin_y: FloatArray
    end_x: FloatArray
    end_y: FloatArray
    is_hit: npt.NDArray[np.bool_]
    dropped: int

    @property
    def hit_count(self) -> int:
        return int(np.count_nonzero(self.is_hit))


def se2_log(delta: Pose2D) -> tuple[float, float, float]:
    """The twist (ux, uy, w) whose exponential is `delta` (constant-velocity arc)."""
    w = delta.theta
    if abs(w) < 1e-9:
        return delta.x, delta.y, w
    half = 0.5 * w
    a = half / math.tan(half)  # (w/2) cot(w/2)
    ux = a * delta.x + half * delta.y
    uy = -half * delta.x + a * delta.y
    return ux, uy, w


def se2_exp_batch(
    ux: FloatArray, uy: FloatArray, w: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """exp of twists, vectorised: (N,) arrays in, the (x, y, theta) of the poses out."""
    small = np.abs(w) < 1e-9
    safe_w = np.where(small, 1.0, w)
    sin_term = np.where(small, 1.0 - w * w / 6.0, np.sin(w) / safe_w)
    cos_term = np.where(small, w / 2.0, (1.0 - np.cos(w)) / safe_w)
    x = sin_term * ux - cos_term * uy
    y = cos_term * ux + sin_term * uy
    return x, y, w


def twist_between(previous: Pose2D, current: Pose2D) -> BodyTwist:
    """The constant body twist that moves `previous` to `current` over their time difference."""
    dt = current.t - previous.t
    if dt <= 1e-6:
        return BodyTwist()
    ux, uy, w = se2_log(current.relative_to(previous))
    return BodyTwist(ux / dt, uy / dt, w / dt)


def sweep_twist(
    odometry: PoseTimeline, scan: LidarScan, fallback_period_s: float
) -> BodyTwist | None:
    """The body twist over the scan's own sweep, from odometry (None if odometry lacks it).

    The sweep runs from the earliest beam time (or `fallback_period_s` before `scan.t` when the
    scan has no usable times) to `scan.t`.
    """
    times = np.asarray(scan.times_s, dtype=np.float64)
    start = scan.t - fallback_period_s
    if times.size and np.all(np.isfinite(times)):
        earliest = float(times.min())
        if 0.01 < scan.t - earliest <= 2.0 * fallback_period_s:
            start = earliest
    begin, end = odometry.at(start), odometry.at(scan.t)
    if begin is None or end is None:
        return None
    return twist_between(begin, end)


def _beam_times(scan: LidarScan, config: SlamConfig) -> FloatArray:
    """Per-beam time offsets from scan.t, s; zeros when the scan's times are unusable."""
    n = len(scan)
    times = np.asarray(scan.times_s, dtype=np.float64)
    if times.shape != (n,) or n == 0 or not np.all(np.isfinite(times)):
        return np.zeros(n)
    offsets = times - scan.t
    limit = 2.0 * config.scan_period_s
    if np.ptp(offsets) == 0.0 or np.max(np.abs(offsets)) > limit:
        return np.zeros(n)
    return offsets


def prepare_scan(scan: LidarScan, config: SlamConfig, twist: BodyTwist | None) -> PreparedScan:
    """Select usable beams and express them in the robot frame at `scan.t`.

    Args:
        scan: The raw scan (ranges m, thetas rad in the robot frame, per-beam times s).
        config: Range limits, laser offset and the no-return policy.
        twist: Body twist during the sweep, or None to skip de-skewing.

    Returns:
        The beams the map update and the search use.
    """
    n = len(scan)
    ranges = np.asarray(scan.ranges_m, dtype=np.float64).reshape(-1)[:n]
    thetas = np.asarray(scan.thetas_rad, dtype=np.float64).reshape(-1)[:n]
    if thetas.shape[0] != ranges.shape[0]:
        n = min(thetas.shape[0], ranges.shape[0])
        ranges, thetas = ranges[:n], thetas[:n]
    finite = np.isfinite(ranges) & np.isfinite(thetas)
    safe = np.where(finite, ranges, -1.0)
    hit = finite & (safe >= config.min_range_m) & (safe <= config.max_range_m)
    traced = np.zeros(n, dtype=bool)
    if config.no_return_range_m is not None:
        traced = finite & (safe == 0.0)
    keep = hit | traced
    length = np.where(hit, safe, config.no_return_range_m or 0.0)[keep]
    angle = thetas[keep]
    end_x = length * np.cos(angle) + config.laser_offset_x_m
    end_y = length * np.sin(angle)
    origin_x = np.full(end_x.shape, config.laser_offset_x_m)
    origin_y = np.zeros(end_x.shape)
    offsets = _beam_times(scan, config)[:n][keep] if len(scan) >= n else np.zeros(angle.shape)
    if config.deskew and twist is not None and offsets.size and np.any(offsets != 0.0):
        px, py, pt = se2_exp_batch(twist.vx * offsets, twist.vy * offsets, twist.omega * offsets)
        c, s = np.cos(pt), np.sin(pt)
        end_x, end_y = px + c * end_x - s * end_y, py + s * end_x + c * end_y
        origin_x, origin_y = px + c * origin_x - s * origin_y, py + s * origin_x + c * origin_y
    return PreparedScan(
        origin_x=np.ascontiguousarray(origin_x),
        origin_y=np.ascontiguousarray(origin_y),
        end_x=np.ascontiguousarray(end_x),
        end_y=np.ascontiguousarray(end_y),
        is_hit=np.ascontiguousarray(hit[keep]),
        dropped=int(n - np.count_nonzero(keep)),
    )


def odometry_step(
    pose: Pose2D, last: Pose2D | None, odom: Pose2D | None, t_s: float, config: SlamConfig
) -> tuple[Pose2D, BodyTwist | None, bool]:
    """`pose` moved by the odometry step from `last` to `odom`, the body twist of that step,
    and whether the step was a jump (too long for the time between: an odometry reset).

    With either odometry pose missing, or after a jump, the pose stays where it is.
    """
    if odom is None or last is None:
        return pose, None, False
    delta = odom.relative_to(last)
    dt = max(0.0, t_s - last.t)
    if (
        math.hypot(delta.x, delta.y) > config.max_odometry_jump_m + config.max_speed_m_s * dt
        or abs(delta.theta) > config.max_odometry_jump_rad + config.max_turn_rate_rad_s * dt
    ):
        return pose, None, True
    return pose.compose(delta), twist_between(last, odom), False
