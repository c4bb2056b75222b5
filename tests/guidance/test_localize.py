"""SLAM pose carried forward by odometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab.types import Pose2D
from server.guidance.localize import (
    OdometryHistory,
    continues,
    correction_change,
    fused_pose,
    map_from_odom,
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
