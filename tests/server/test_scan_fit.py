"""The scan's fit on the map at a pose (`server.model.scan_fit`): the check of a pose estimate.
A room 4 m x 3 m; the scan taken at a known pose fits it there, a pose 160° off does not."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab.types import LidarScan, OccupancyGrid, Pose2D
from server.model.scan_fit import pose_fit, scan_fit

CELL_M = 0.05


def room() -> OccupancyGrid:
    """Walls around x 0..4 m, y 0..3 m (cells of 5 cm), free inside, unknown outside."""
    cells = np.zeros((80, 100), dtype=np.int8)  # origin (-0.5, -0.5): x 0 m is column 10
    cells[10:71, 10:91] = -127
    cells[10, 10:91] = cells[70, 10:91] = 127  # y = 0 and 3 m
    cells[10:71, 10] = cells[10:71, 90] = 127  # x = 0 and 4 m
    return OccupancyGrid(cells, -0.5, -0.5, CELL_M)


def scan_from(pose: Pose2D, beams: int = 180) -> LidarScan:
    """The ranges from `pose` to the room's walls (x 0..4, y 0..3 m), beam by beam."""
    thetas = np.linspace(0.0, 2 * np.pi, beams, endpoint=False)
    a = pose.theta + thetas
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (4.0 - pose.x) / c, np.where(c < 0, (0.0 - pose.x) / c, np.inf))
        ty = np.where(s > 0, (3.0 - pose.y) / s, np.where(s < 0, (0.0 - pose.y) / s, np.inf))
    return LidarScan(0.0, np.minimum(tx, ty), thetas, np.zeros(beams))


TRUE = Pose2D(1.0, 1.0, 0.3)


def test_the_scan_fits_where_it_was_taken() -> None:
    fit, count = scan_fit(room(), scan_from(TRUE), TRUE)
    assert fit is not None and fit > 0.95 and count == 180


def test_a_heading_160_degrees_off_fits_much_worse_and_is_flagged() -> None:
    wrong = Pose2D(TRUE.x, TRUE.y, TRUE.theta + math.radians(160))
    verdict = pose_fit(room(), scan_from(TRUE), TRUE, wrong)
    assert verdict.new_fit is not None and verdict.current_fit is not None
    assert verdict.new_fit < 0.5 < 0.95 < verdict.current_fit
    assert verdict.much_worse


def test_a_small_correction_is_not_flagged() -> None:
    near = Pose2D(TRUE.x + 0.04, TRUE.y - 0.03, TRUE.theta + math.radians(2))
    assert not pose_fit(room(), scan_from(TRUE), TRUE, near).much_worse


def test_a_lost_estimate_corrected_is_not_flagged() -> None:
    """The current estimate is the wrong one (SLAM lost): the right pose fits better."""
    lost = Pose2D(TRUE.x, TRUE.y, TRUE.theta + math.radians(160))
    verdict = pose_fit(room(), scan_from(TRUE), lost, TRUE)
    assert verdict.new_fit is not None and verdict.new_fit > 0.95 and not verdict.much_worse


def test_no_map_no_scan_or_no_returns_give_no_verdict() -> None:
    scan = scan_from(TRUE)
    assert pose_fit(None, scan, TRUE, TRUE) == pose_fit(room(), None, TRUE, TRUE)
    assert pose_fit(None, scan, TRUE, TRUE).new_fit is None
    blind = LidarScan(0.0, np.zeros(180), scan.thetas_rad, scan.times_s)
    verdict = pose_fit(room(), blind, TRUE, TRUE)
    assert verdict.new_fit is None and verdict.returns == 0 and not verdict.much_worse


def test_returns_off_the_map_are_misses() -> None:
    far = Pose2D(40.0, 40.0, 0.0)  # every return off the grid
    verdict = pose_fit(room(), scan_from(TRUE), TRUE, far)
    assert verdict.new_fit == 0.0 and verdict.returns == 180 and verdict.much_worse


def test_returns_of_no_range_and_nan_are_left_out() -> None:
    scan = scan_from(TRUE)
    ranges = scan.ranges_m.copy()
    ranges[:90] = 0.0
    ranges[90:100] = np.nan
    fit, count = scan_fit(room(), LidarScan(0.0, ranges, scan.thetas_rad, scan.times_s), TRUE)
    assert count == 80 and fit == pytest.approx(1.0)  # 90 of no range and 10 NaN left out
