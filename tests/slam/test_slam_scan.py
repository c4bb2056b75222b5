"""Beam preparation and de-skewing, SE(2) exp/log, the pose timeline."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from slam_synthetic import ROOM_SEGMENTS, cast

from botlab.pose_timeline import PoseTimeline
from botlab.types import LidarScan, Pose2D
from server.slam.config import SlamConfig
from server.slam.scan import (
    BodyTwist,
    PreparedScan,
    prepare_scan,
    se2_exp_batch,
    se2_log,
    sweep_twist,
)

small = st.floats(-2.0, 2.0)


@given(small, small, st.floats(-3.0, 3.0))
def test_se2_exp_undoes_log(x: float, y: float, theta: float) -> None:
    ux, uy, w = se2_log(Pose2D(x, y, theta))
    px, py, pt = se2_exp_batch(np.array([ux]), np.array([uy]), np.array([w]))
    assert (px[0], py[0], pt[0]) == pytest.approx((x, y, theta), abs=1e-9)


def test_deskew_puts_the_beams_of_a_turning_robot_where_the_walls_are() -> None:
    # The robot turns at 2 rad/s on the spot at (0.5, 0.3) during one 0.125 s sweep.
    omega, period, n = 2.0, 0.125, 360
    t_end = 10.0
    times = t_end - period + (np.arange(n) + 0.5) * period / n
    thetas = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    headings = omega * (times - t_end)  # heading 0 at t_end
    ranges = cast(ROOM_SEGMENTS, np.full(n, 0.5), np.full(n, 0.3), headings + thetas, 6.0)
    scan = LidarScan(t_end, ranges, thetas, times)
    config = SlamConfig(max_range_m=6.0)
    skewed = prepare_scan(scan, config, None)
    fixed = prepare_scan(scan, config, BodyTwist(0.0, 0.0, omega))

    def error(prepared: PreparedScan) -> float:
        """Median gap between each beam's end and the wall in its direction, m."""
        directions = np.arctan2(prepared.end_y, prepared.end_x)
        walls = cast(ROOM_SEGMENTS, np.full(n, 0.5), np.full(n, 0.3), directions, 6.0)
        return float(np.median(np.abs(np.hypot(prepared.end_x, prepared.end_y) - walls)))

    assert error(fixed) < 1e-6 < 0.01 < error(skewed)


def test_beam_selection_drops_bad_beams_and_traces_no_returns_when_asked() -> None:
    ranges = np.array([1.0, np.nan, 0.0, 0.01, 50.0, 2.0])
    thetas = np.linspace(0.0, 1.0, 6)
    scan = LidarScan(1.0, ranges, thetas, np.full(6, 1.0))
    plain = prepare_scan(scan, SlamConfig(max_range_m=10.0), None)
    assert plain.hit_count == 2 and plain.dropped == 4
    traced = prepare_scan(scan, SlamConfig(max_range_m=10.0, no_return_range_m=4.0), None)
    assert traced.hit_count == 2 and len(traced.is_hit) == 3
    free = ~traced.is_hit
    assert np.hypot(traced.end_x[free], traced.end_y[free]) == pytest.approx([4.0])


def test_sweep_twist_comes_from_odometry_over_the_sweep() -> None:
    line = PoseTimeline()
    ts = 0.05 * np.arange(20)
    xs, ys, ths = se2_exp_batch(0.2 * ts, 0.0 * ts, 1.0 * ts)  # 0.2 m/s forward, 1 rad/s
    for t, x, y, th in zip(ts, xs, ys, ths, strict=True):
        line.append(Pose2D(float(x), float(y), float(th), float(t)))
    n = 10
    scan = LidarScan(0.8, np.ones(n), np.zeros(n), np.linspace(0.675, 0.8, n))
    twist = sweep_twist(line, scan, 0.125)
    assert twist is not None and twist.omega == pytest.approx(1.0, rel=1e-6)
    assert twist.vx == pytest.approx(0.2, rel=0.01) and abs(twist.vy) < 1e-3


def test_timeline_interpolates_across_the_angle_wrap_and_refuses_gaps() -> None:
    line = PoseTimeline(max_gap_s=1.0, max_extrapolation_s=0.1)
    assert line.append(Pose2D(0.0, 0.0, math.pi - 0.1, 0.0))
    assert line.append(Pose2D(1.0, 2.0, -math.pi + 0.1, 0.5))
    assert not line.append(Pose2D(0.0, 0.0, 0.0, 0.5))  # repeated time
    assert not line.append(Pose2D(math.nan, 0.0, 0.0, 0.7))
    mid = line.at(0.25)
    assert mid is not None and (mid.x, mid.y) == pytest.approx((0.5, 1.0))
    assert abs(mid.theta) == pytest.approx(math.pi)
    assert line.at(0.55) is not None and line.at(0.7) is None and line.at(-0.2) is None
    assert line.append(Pose2D(0.0, 0.0, 0.0, 5.0))
    assert line.at(3.0) is None  # inside a 4.5 s gap
    assert line.rejected == 2
