"""One converter per message type, round-trip tested."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from botlab import codec
from botlab.types import LidarScan, OccupancyGrid, Pose2D, Twist2D, wrap_angle
from lcmtypes import lidar_t, motion_cmd_t, occupancy_grid_t, pose2D_t

finite = st.floats(-1e3, 1e3, width=32)


@given(finite, finite, st.floats(-3.0, 3.0, width=32), st.integers(0, 10**12))
def test_pose_round_trip(x: float, y: float, theta: float, utime: int) -> None:
    pose = Pose2D(x, y, theta, utime / 1e6)
    back = codec.pose_from_lcm(pose2D_t.decode(codec.pose_to_lcm(pose).encode()))
    assert (back.x, back.y, back.theta) == (x, y, theta)
    assert codec.s_to_us(back.t) == utime


def test_twist_round_trip() -> None:
    twist = Twist2D(0.25, -0.5, 12.5)
    assert codec.twist_from_lcm(codec.twist_to_lcm(twist)) == twist


def test_scan_round_trip() -> None:
    n = 360
    scan = LidarScan(
        t=3.0,
        ranges_m=np.linspace(0.0, 6.0, n, dtype=np.float32).astype(np.float64),
        thetas_rad=np.linspace(0.01, 2 * np.pi, n, dtype=np.float32).astype(np.float64),
        times_s=np.linspace(2.875, 3.0, n),
        intensities=np.ones(n),
    )
    back = codec.scan_from_lcm(lidar_t.decode(codec.scan_to_lcm(scan).encode()))
    np.testing.assert_array_equal(back.ranges_m, scan.ranges_m)
    np.testing.assert_array_equal(back.thetas_rad, scan.thetas_rad)
    np.testing.assert_allclose(back.times_s, scan.times_s, atol=1e-6)


def test_grid_round_trip() -> None:
    cells = np.random.default_rng(1).integers(-127, 128, size=(30, 40)).astype(np.int8)
    grid = OccupancyGrid(cells, -1.5, -2.0, 0.05, 7.0)
    back = codec.grid_from_lcm(occupancy_grid_t.decode(codec.grid_to_lcm(grid).encode()))
    np.testing.assert_array_equal(back.cells, cells)
    assert (back.width, back.height, back.origin_x_m) == (40, 30, -1.5)
    assert math.isclose(back.cell_size_m, 0.05, rel_tol=1e-6)  # float32 on the wire


def test_pose_algebra() -> None:
    a = Pose2D(1.0, 2.0, 0.5)
    b = Pose2D(-0.3, 0.7, -2.0)
    rel = b.relative_to(a)
    again = a.compose(rel)
    assert math.isclose(again.x, b.x, abs_tol=1e-12)
    assert math.isclose(again.y, b.y, abs_tol=1e-12)
    assert math.isclose(wrap_angle(again.theta - b.theta), 0.0, abs_tol=1e-12)
    assert wrap_angle(math.pi) == math.pi and wrap_angle(-math.pi) == math.pi


def test_planner_status_round_trip() -> None:
    from botlab.types import PlanCode, PlannerStatus
    from lcmtypes import planner_status_t

    status = PlannerStatus(PlanCode.GOAL_ADJUSTED, Pose2D(1.5, -2.0, 0.5, 3.0), 7, 4.25, 1.5, 2,
                           "goal moved", 3.0)  # fmt: skip
    back = codec.planner_status_from_lcm(
        planner_status_t.decode(codec.planner_status_to_lcm(status).encode())
    )
    assert back == status
    assert int(PlanCode.NO_MAP) == planner_status_t.NO_MAP
    assert int(PlanCode.GOAL_OUTSIDE_MAP) == planner_status_t.GOAL_OUTSIDE_MAP


def test_motion_cmd_carries_the_amount_in_its_kinds_field() -> None:
    fwd = motion_cmd_t.decode(
        codec.motion_cmd_to_lcm(7, motion_cmd_t.FORWARD, -0.5, speed=-0.2, t_s=2.0).encode()
    )
    assert (fwd.id, fwd.distance_m, fwd.angle_rad, fwd.utime) == (7, -0.5, 0.0, 2_000_000)
    assert fwd.speed == pytest.approx(0.2)
    turn = codec.motion_cmd_to_lcm(8, motion_cmd_t.TURN, 1.5, tolerance=-0.01)
    assert (turn.distance_m, turn.angle_rad) == (0.0, 1.5)
    assert turn.tolerance == pytest.approx(0.01)
    stop = codec.motion_cmd_to_lcm(9, motion_cmd_t.STOP, 3.0)
    assert (stop.kind, stop.distance_m, stop.angle_rad) == (motion_cmd_t.STOP, 0.0, 0.0)
