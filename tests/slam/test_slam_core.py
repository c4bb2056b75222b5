"""CoreSlam on a synthetic room: accuracy, determinism, modes, bad input."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from slam_synthetic import SyntheticRun, make_run, static_scan

from botlab.types import LidarScan, Pose2D
from server.slam.config import MAEBOT_NODE, SlamConfig
from server.slam.grid import UNKNOWN
from server.slam.slam import CoreSlam

CONFIG = dataclasses.replace(MAEBOT_NODE, map_size_pixels=800, map_size_meters=10.0)


@pytest.fixture(scope="module")
def run() -> SyntheticRun:
    return make_run(duration_s=20.0, seed=3)


def drive(slam: CoreSlam, run: SyntheticRun) -> list[Pose2D]:
    return [slam.update(scan, odom) for scan, odom in zip(run.scans, run.odometry, strict=True)]


def rmse(poses: list[Pose2D], truth: list[Pose2D]) -> float:
    errors = [math.hypot(p.x - t.x, p.y - t.y) for p, t in zip(poses, truth, strict=True)]
    return float(np.sqrt(np.mean(np.square(errors))))


def test_slam_pose_stays_near_the_truth_and_beats_odometry(run: SyntheticRun) -> None:
    slam = CoreSlam(CONFIG, initial_pose=run.truth[0])
    poses = drive(slam, run)
    slam_error, odom_error = rmse(poses, run.truth), rmse(run.odometry, run.truth)
    assert slam_error < 0.04
    assert slam_error < odom_error / 2
    assert slam.stats.processed == len(run.scans)


def test_same_seed_same_run_other_seed_other_run(run: SyntheticRun) -> None:
    first = drive(CoreSlam(CONFIG, initial_pose=run.truth[0]), run)
    again = drive(CoreSlam(CONFIG, initial_pose=run.truth[0]), run)
    other = drive(CoreSlam(dataclasses.replace(CONFIG, seed=99), initial_pose=run.truth[0]), run)
    assert first == again
    assert first != other


def test_mapping_only_follows_odometry_and_builds_a_map(run: SyntheticRun) -> None:
    slam = CoreSlam(CONFIG, mode="mapping_only", initial_pose=run.odometry[0])
    poses = drive(slam, run)
    for pose, odom in zip(poses, run.odometry, strict=True):
        assert pose.x == pytest.approx(odom.x, abs=1e-9)
        assert pose.theta == pytest.approx(odom.theta, abs=1e-9)
    grid = slam.occupancy_grid()
    assert (grid.cells > 60).sum() > 100 and (grid.cells < -60).sum() > 1000


def test_localization_only_uses_the_loaded_map_and_leaves_it_alone(run: SyntheticRun) -> None:
    mapper = CoreSlam(CONFIG, initial_pose=run.truth[0])
    drive(mapper, run)
    grid = mapper.occupancy_grid()
    localizer = CoreSlam(CONFIG, mode="localization_only", initial_pose=run.truth[0])
    localizer.load_grid(grid)
    before = localizer.map.values.copy()
    poses = drive(localizer, run)
    assert np.array_equal(localizer.map.values, before)
    assert rmse(poses, run.truth) < 0.04


def test_occupancy_grid_uses_the_mbot_convention() -> None:
    slam = CoreSlam(CONFIG)
    assert np.all(slam.occupancy_grid().cells == 0)  # all unknown
    slam.update(static_scan(0.0, 0.0, 0.0, 1.0), Pose2D(0.0, 0.0, 0.0, 1.0))
    grid = slam.occupancy_grid()
    assert grid.cells.dtype == np.int8 and grid.cell_size_m == pytest.approx(CONFIG.cell_size_m)
    inv = 1.0 / grid.cell_size_m
    wall = grid.cells[int((0.0 - grid.origin_y_m) * inv), int((2.999 - grid.origin_x_m) * inv)]
    free = grid.cells[int((0.0 - grid.origin_y_m) * inv), int((1.5 - grid.origin_x_m) * inv)]
    assert wall > 0 > free
    coarse = slam.occupancy_grid(factor=2)
    assert coarse.width == grid.width // 2 and coarse.cell_size_m == pytest.approx(
        2 * grid.cell_size_m
    )
    assert len(slam.map_bytes()) == grid.width * grid.height


def _scan(t: float, ranges: np.ndarray) -> LidarScan:
    thetas = np.linspace(0.0, 2 * math.pi, ranges.size, endpoint=False)
    return LidarScan(t, ranges, thetas, np.full(ranges.size, t))


def test_bad_scans_are_counted_and_slam_goes_on() -> None:
    slam = CoreSlam(CONFIG, initial_pose=Pose2D())
    good = static_scan(0.0, 0.0, 0.0, 1.0)
    slam.update(good, Pose2D(t=1.0))
    nan_ranges = good.ranges_m.copy()
    nan_ranges[::3] = np.nan
    slam.update(dataclasses.replace(good, t=1.1, ranges_m=nan_ranges), Pose2D(t=1.1))
    slam.update(_scan(1.2, np.zeros(360)), Pose2D(t=1.2))  # no returns at all
    slam.update(_scan(1.3, np.zeros(0)), Pose2D(t=1.3))  # empty
    slam.update(dataclasses.replace(good, t=1.3), Pose2D(t=1.3))  # repeated time
    slam.update(dataclasses.replace(good, t=0.5), Pose2D(t=0.5))  # out of order
    slam.update(dataclasses.replace(good, t=1.4), Pose2D(math.nan, 0.0, 0.0, 1.4))
    pose = slam.update(dataclasses.replace(good, t=1.5), Pose2D(t=1.5))
    assert slam.stats.stale == 2
    assert slam.stats.sparse == 2
    assert slam.stats.dropped_beams >= 120 + 360
    assert math.hypot(pose.x, pose.y) < 0.02 and abs(pose.theta) < 0.02


def test_an_odometry_jump_is_ignored_and_counted() -> None:
    slam = CoreSlam(CONFIG, initial_pose=Pose2D())
    for k in range(3):
        slam.update(static_scan(0.0, 0.0, 0.0, 1.0 + k), Pose2D(t=1.0 + k))
    pose = slam.update(static_scan(0.0, 0.0, 0.0, 4.0), Pose2D(5.0, -3.0, 2.0, 4.0))
    assert slam.stats.odometry_jumps == 1
    assert math.hypot(pose.x, pose.y) < 0.02


def test_a_lifted_robot_is_found_again_and_counted() -> None:
    slam = CoreSlam(CONFIG, initial_pose=Pose2D())
    for k in range(5):
        slam.update(static_scan(0.0, 0.0, 0.0, 1.0 + k), Pose2D(t=1.0 + k))
    # Carried 0.66 m and turned 100° without the wheels noticing.
    true = Pose2D(0.55, -0.4, math.radians(100))
    for k in range(4):
        pose = slam.update(static_scan(true.x, true.y, true.theta, 10.0 + k), Pose2D(t=10.0 + k))
    assert slam.stats.poor_matches >= 1 and slam.stats.relocalizations >= 1
    assert math.hypot(pose.x - true.x, pose.y - true.y) < 0.03
    assert abs(pose.theta - true.theta) < 0.03
    assert slam.stats.processed == 9


def test_a_clock_restart_is_not_mistaken_for_stale_scans() -> None:
    slam = CoreSlam(CONFIG, initial_pose=Pose2D())
    slam.update(static_scan(0.0, 0.0, 0.0, 100.0), Pose2D(t=100.0))
    slam.update(static_scan(0.0, 0.0, 0.0, 1.0), Pose2D(t=1.0))
    assert slam.stats.clock_restarts == 1 and slam.stats.stale == 0


def test_reset_blanks_the_map_and_switches_mode() -> None:
    slam = CoreSlam(CONFIG, initial_pose=Pose2D())
    slam.update(static_scan(0.0, 0.0, 0.0, 1.0), Pose2D(t=1.0))
    assert np.any(slam.map.values != UNKNOWN)
    slam.reset(mode="mapping_only", retain_pose=False)
    assert slam.mode == "mapping_only" and np.all(slam.map.values == UNKNOWN)
    assert slam.pose == Pose2D()


def test_config_overrides_are_typed_and_checked() -> None:
    config = SlamConfig().with_overrides({"hole_width_mm": "150", "deskew": "false"})
    assert config.hole_width_mm == 150.0 and config.deskew is False
    assert SlamConfig().with_overrides({"no_return_range_m": "none"}).no_return_range_m is None
    with pytest.raises(ValueError, match="unknown SLAM parameter"):
        SlamConfig().with_overrides({"bogus": "1"})
    with pytest.raises(ValueError):
        SlamConfig(map_quality=0)
