"""SLAM pose carried forward by odometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab.types import Pose2D
from server.guidance.localize import (
    OdometryHistory,
    carry_forward,
    continues,
    correction_change,
    fused_pose,
    map_from_odom,
    pose_freshness,
)


def test_history_interpolates_and_forgets() -> None:
    h = OdometryHistory(span_s=1.0)
    for i in range(30):
        h = h.add(Pose2D(0.1 * i, 0.0, 0.0, 0.1 * i))
    assert h.poses[0].t >= 2.9 - 1.0 - 1e-9
    mid = h.at(2.55)
    assert mid is not None
    assert mid.x == pytest.approx(2.55)
    assert h.at(0.5) is None  # forgotten
    assert h.add(Pose2D(9.0, 9.0, 0.0, 1.0)) is h  # out of order: dropped


def test_heading_interpolates_across_pi() -> None:
    h = OdometryHistory().add(Pose2D(0, 0, 3.1, 0.0)).add(Pose2D(0, 0, -3.1, 1.0))
    mid = h.at(0.5)
    assert mid is not None
    assert abs(abs(mid.theta) - math.pi) < 1e-6


def test_fused_pose_is_slam_fix_moved_by_odometry_in_map_frame() -> None:
    # odometry frame rotated 90° from the map: odometry x is map y
    slam = Pose2D(2.0, 3.0, math.pi / 2, 10.0)
    odom_at = Pose2D(0.0, 0.0, 0.0, 10.0)
    correction = map_from_odom(slam, odom_at)
    now = fused_pose(slam, correction, Pose2D(0.5, 0.0, 0.1, 10.2))
    assert (now.x, now.y, now.theta) == pytest.approx((2.0, 3.5, math.pi / 2 + 0.1))
    assert now.t == 10.0
    assert fused_pose(slam, None, None) == slam


def test_odometry_that_jumps_does_not_continue() -> None:
    a = Pose2D(1.0, 1.0, 0.0, 10.0)
    assert continues(a, Pose2D(1.006, 1.0, 0.01, 10.02), 3.0, 20.0)
    assert not continues(a, Pose2D(0.0, 0.0, 0.0, 10.02), 3.0, 20.0), "reset to the origin"
    assert not continues(a, Pose2D(1.0, 1.0, 2.0, 10.02), 3.0, 20.0), "half a turn in 20 ms"


def test_correction_change_is_how_far_the_pose_moves_now() -> None:
    odom_now = Pose2D(2.0, 0.0, 0.0)
    before = Pose2D()
    after = Pose2D(0.0, 0.0, 0.1)  # rotated about the odometry origin, 2 m away
    moved, turned = correction_change(before, after, odom_now)
    assert moved == pytest.approx(2.0 * 2.0 * math.sin(0.05))
    assert turned == pytest.approx(0.1)


def test_poses_at_interpolates_many_times_across_pi() -> None:
    h = OdometryHistory().add(Pose2D(0.0, 0.0, 3.1, 0.0)).add(Pose2D(1.0, 0.0, -3.1, 1.0))
    at = h.poses_at(np.array([0.5, 2.0]))
    assert at is not None
    assert at[0, 0] == pytest.approx(0.5) and abs(math.cos(at[0, 2]) + 1.0) < 1e-6
    assert at[1, 0] == pytest.approx(1.0), "held at the end"
    assert OdometryHistory().poses_at(np.array([0.0])) is None


def test_carry_forward_is_the_fix_moved_by_the_odometry_increment_in_its_own_frame() -> None:
    # the odometry frame is turned and shifted from the map; the robot turned 30° at the fix
    slam = Pose2D(4.0, -1.0, math.radians(30.0), 20.0)
    odom_at = Pose2D(7.0, 2.0, -1.0, 20.0)
    # since the fix: 0.6 m forward and 0.2 m left in the robot's frame at the fix, 0.4 rad left
    odom_now = odom_at.compose(Pose2D(0.6, 0.2, 0.4))
    odom_now = Pose2D(odom_now.x, odom_now.y, odom_now.theta, 23.0)
    pose, odometry_s = carry_forward(slam, map_from_odom(slam, odom_at), odom_now)
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    expect = (4.0 + 0.6 * c - 0.2 * s, -1.0 + 0.6 * s + 0.2 * c, math.radians(30.0) + 0.4)
    assert (pose.x, pose.y, pose.theta) == pytest.approx(expect)
    assert pose.t == 20.0, "it keeps the fix's stamp: its age is the fix's"
    assert odometry_s == 23.0
    assert carry_forward(slam, None, odom_now) == (slam, None), "no correction: the fix alone"
    older = Pose2D(0.0, 0.0, 0.0, 19.0)
    assert carry_forward(slam, map_from_odom(slam, odom_at), older) == (slam, None)


def test_a_carried_pose_expires_after_its_time_or_distance_or_with_its_odometry() -> None:
    def fresh(now_s: float, odometry_s: float | None = None, carried_m: float = 0.0) -> str:
        limits = {"stale_s": 1.0, "carry_max_s": 5.0, "carry_max_m": 1.0}
        return pose_freshness(10.0, odometry_s, carried_m, now_s, **limits)

    assert fresh(10.9) == "fresh"
    assert fresh(11.1) == "stale", "not carried: an old fix is not driven on"
    assert fresh(11.1, 11.05, 0.1) == "carried"
    assert fresh(14.9, 14.85, 0.9) == "carried"
    assert fresh(15.1, 15.05, 0.5) == "stale", "carried too long"
    assert fresh(13.0, 12.95, 1.1) == "stale", "carried too far"
    assert fresh(13.0, 11.5, 0.2) == "stale", "the odometry fell silent too"
    assert fresh(13.0, 12.95, math.nan) == "stale"
    none = pose_freshness(None, 1.0, 0.0, 1.0, stale_s=1.0, carry_max_s=5.0, carry_max_m=1.0)
    assert none == "stale"
