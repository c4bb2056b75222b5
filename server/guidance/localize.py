"""Pose between SLAM fixes: the last SLAM pose carried forward by wheel odometry.

SLAM poses come at the scan rate (about 8 Hz) and a little late; odometry comes at 25-50 Hz.
The tracker steers on `map_T_odom ⊕ odom_now`, where `map_T_odom = slam ⊕ odom_at_slam⁻¹` is
refreshed at every SLAM pose, with `odom_at_slam` interpolated in a short odometry history.
The result keeps the SLAM fix's time stamp, so its age still says how old the last fix is.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from botlab.types import Pose2D, wrap_angle


@dataclass(frozen=True)
class OdometryHistory:
    """Recent odometry poses, oldest first (odometry frame, their `t` in s).

    Attributes:
        poses: The poses, sorted by time.
        span_s: How much history to keep, s.
    """

    poses: tuple[Pose2D, ...] = ()
    span_s: float = 2.0

    def add(self, pose: Pose2D) -> OdometryHistory:
        """This history with `pose` appended (out-of-order poses are dropped)."""
        poses = self.poses
        if poses and pose.t <= poses[-1].t:
            return self
        first = 0  # sorted by time: the poses older than span_s are the first ones
        while first < len(poses) and pose.t - poses[first].t > self.span_s:
            first += 1
        return OdometryHistory((*poses[first:], pose), self.span_s)

    def at(self, t_s: float) -> Pose2D | None:
        """Odometry pose at time t_s, interpolated; None if t_s is outside the history."""
        poses = self.poses
        if not poses or t_s < poses[0].t - 1e-6 or t_s > poses[-1].t + 0.1:
            return None
        if t_s >= poses[-1].t:
            return poses[-1]
        k = bisect.bisect_left([p.t for p in poses], t_s)
        if k == 0:
            return poses[0]
        a, b = poses[k - 1], poses[k]
        f = (t_s - a.t) / (b.t - a.t)
        return Pose2D(
            a.x + f * (b.x - a.x),
            a.y + f * (b.y - a.y),
            wrap_angle(a.theta + f * wrap_angle(b.theta - a.theta)),
            t_s,
        )

    def poses_at(self, times_s: npt.NDArray[np.float64]) -> npt.NDArray[np.float64] | None:
        """(N, 3) x, y, theta interpolated at each of `times_s` (held at the ends of the
        history), or None without history."""
        if not self.poses:
            return None
        t, x, y, theta = np.array([(p.t, p.x, p.y, p.theta) for p in self.poses]).T
        at = np.asarray(times_s, dtype=np.float64)
        xs, ys = np.interp(at, t, x), np.interp(at, t, y)
        return np.column_stack([xs, ys, np.interp(at, t, np.unwrap(theta))])


def continues(previous: Pose2D, pose: Pose2D, max_speed_m_s: float, max_turn_rad_s: float) -> bool:
    """True if odometry could have moved from `previous` to `pose` in the time between them
    (False: it was reset, or the bot restarted)."""
    dt_s = max(pose.t - previous.t, 0.0)
    moved = math.hypot(pose.x - previous.x, pose.y - previous.y)
    turned = abs(wrap_angle(pose.theta - previous.theta))
    return moved <= 0.05 + max_speed_m_s * dt_s and turned <= 0.2 + max_turn_rad_s * dt_s


def correction_change(before: Pose2D, after: Pose2D, odom_now: Pose2D) -> tuple[float, float]:
    """How far and how much a new map_T_odom correction moves the robot's map pose now: the
    distance, m, and the absolute turn, rad (a SLAM loop closure makes these large)."""
    a, b = before.compose(odom_now), after.compose(odom_now)
    return math.hypot(b.x - a.x, b.y - a.y), abs(wrap_angle(b.theta - a.theta))


def map_from_odom(slam: Pose2D, odom_at_slam: Pose2D) -> Pose2D:
    """The transform map_T_odom = slam ⊕ odom⁻¹ (both at the same instant)."""
    return slam.compose(odom_at_slam.inverse())


def fused_pose(slam: Pose2D, correction: Pose2D | None, odom_now: Pose2D | None) -> Pose2D:
    """The robot's map pose now: correction ⊕ odom_now, or the SLAM pose without odometry.

    The result carries the SLAM pose's time stamp (the age of the absolute fix).
    """
    return carry_forward(slam, correction, odom_now)[0]


def carry_forward(
    slam: Pose2D, correction: Pose2D | None, odom_now: Pose2D | None
) -> tuple[Pose2D, float | None]:
    """The robot's map pose now (as `fused_pose`) and the time of the odometry pose it was
    carried to, s (None: not carried, the SLAM pose alone).

    With `correction = slam ⊕ odom_at_fix⁻¹` this is `slam ⊕ (odom_at_fix⁻¹ ⊕ odom_now)`: the
    fix moved by the odometry increment since it, in the robot's frame at the fix.
    """
    if correction is None or odom_now is None or odom_now.t < slam.t:
        return slam, None
    p = correction.compose(odom_now)
    if not (math.isfinite(p.x) and math.isfinite(p.y) and math.isfinite(p.theta)):
        return slam, None
    return Pose2D(p.x, p.y, p.theta, slam.t), odom_now.t


PoseFreshness = Literal["fresh", "carried", "stale"]


def pose_freshness(
    fix_s: float | None,
    odometry_s: float | None,
    carried_m: float,
    now_s: float,
    *,
    stale_s: float,
    carry_max_s: float,
    carry_max_m: float,
) -> PoseFreshness:
    """Whether a pose may be driven on at `now_s`.

    Args:
        fix_s: Time of the SLAM fix the pose comes from, s (None: no pose).
        odometry_s: Time of the odometry pose it was carried to, s (None: not carried).
        carried_m: Odometry distance run since the fix, m.
        now_s: Current time, s.
        stale_s: A fix up to this old is fresh, s.
        carry_max_s: Older, but up to this old, it is carried if the odometry is fresh (at most
            `stale_s` old) and has run at most `carry_max_m` since the fix, s.
        carry_max_m: See `carry_max_s`, m.

    Returns:
        fresh (drive), carried (drive slowly, on odometry) or stale (stop and wait).
    """
    if fix_s is None:
        return "stale"
    if now_s - fix_s <= stale_s:
        return "fresh"
    if odometry_s is None or now_s - odometry_s > stale_s:
        return "stale"
    if now_s - fix_s > carry_max_s or not carried_m <= carry_max_m:
        return "stale"
    return "carried"
