"""Graph SLAM: the growing tiled map, loop closure, false-loop rejection, determinism."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from slam_synthetic import SyntheticRun
from slam_worlds import box, corridor, drive, scan_at, segments_array

from botlab.types import Pose2D
from server.slam.config import MAEBOT_NODE, GraphConfig
from server.slam.graphslam import GraphSlam, verify_loop
from server.slam.matcher import Window
from server.slam.tiles import TILE_CELLS, TiledMap

CONFIG = MAEBOT_NODE.with_overrides({"map_size_pixels": "800", "map_size_meters": "20"})
"""The node's sensor settings at 2.5 cm cells (quicker)."""


def run_slam(slam: GraphSlam, run: SyntheticRun) -> list[Pose2D]:
    return [slam.update(scan, odom) for scan, odom in zip(run.scans, run.odometry, strict=True)]


def error_m(a: Pose2D, b: Pose2D) -> float:
    return math.hypot(a.x - b.x, a.y - b.y)


def test_tiles_allocate_where_rays_pass_and_report_what_changed() -> None:
    grid = TiledMap(0.05)
    assert grid.to_occupancy_grid().cells.shape == (1, 1)  # empty: one unknown cell
    ox, oy = np.zeros(1), np.zeros(1)
    grid.insert_rays(
        ox,
        oy,
        np.array([2.02]),
        np.zeros(1),
        np.ones(1, bool),
        hole_width_m=0.2,
        quality=100,
        free_quality=25,
    )
    first = grid.generation
    assert 1 <= grid.tile_count <= 4
    far = np.array([500.0]), np.array([-300.0])
    grid.insert_rays(
        far[0],
        far[1],
        far[0] + 1.02,
        far[1],
        np.ones(1, bool),
        hole_width_m=0.2,
        quality=100,
        free_quality=25,
    )
    # Two specks 580 m apart: a handful of tiles, not a 580 m square of cells.
    assert grid.tile_count <= 8 and grid.memory_bytes < 1_000_000
    changed = grid.changed_since(first)
    assert changed and all(t.tx * TILE_CELLS * 0.05 > 400 for t in changed)
    assert all(t.generation > first for t in changed)
    assert grid.changed_since(grid.generation) == []
    cells = grid.to_occupancy_grid(include_m=(-1, -1, 1, 1)).cells
    assert (cells > 30).sum() >= 2 and (cells < -30).any()
    seen = grid.generation
    grid.clear()
    assert grid.cleared_since(seen) and grid.tile_count == 0


def l_corridor() -> tuple[np.ndarray, list[tuple[float, float]]]:
    """A corridor 24 m east, then one 16 m north: beyond a 20 m square around the start."""
    south = corridor(-1.0, 25.0, 0.0, 2.0)
    north = [(x, y, x2, y2) for (y, x, y2, x2) in corridor(1.0, 18.0, 24.0, 2.0)]
    ends = [(-1.0, -1.0, -1.0, 1.0), (23.0, 17.0, 25.0, 17.0)]
    cut = [(x0, y0, x1, y1) for (x0, y0, x1, y1) in south if not (x0 > 22.9 and y0 > 0.5)]
    return segments_array(cut + north + ends), [(0.0, 0.0), (24.0, 0.0), (24.0, 16.0)]


def test_a_drive_off_the_initial_extent_keeps_map_and_pose_right() -> None:
    world, route = l_corridor()
    run = drive(world, route, speed_m_s=0.8, odom_scale_error=0.04, odom_heading_drift=0.02)
    slam = GraphSlam(CONFIG, initial_pose=run.truth[0])
    poses = run_slam(slam, run)
    assert max(error_m(p, t) for p, t in zip(poses, run.truth, strict=True)) < 0.08
    grid = slam.occupancy_grid()
    assert grid.origin_x_m + grid.width * grid.cell_size_m > 25.0
    assert grid.origin_y_m + grid.height * grid.cell_size_m > 17.0
    # The far end of the north corridor is mapped where it is: its east wall at x = 25 (or
    # 25.5 in a niche), its west wall at x = 23 (or 22.5).
    inv = 1.0 / grid.cell_size_m
    rows = ((np.arange(12.0, 16.0, 0.25) - grid.origin_y_m) * inv).astype(int)
    for wall_x in (23.0, 25.0):
        cols = ((np.array([wall_x - 0.55, wall_x + 0.55]) - grid.origin_x_m) * inv).astype(int)
        band = grid.cells[rows, cols[0] : cols[1]]
        walls = (band > 50).any(axis=1)
        assert walls.mean() > 0.9
    # Memory follows the area seen: well below the bounding box of the L.
    box_cells = grid.width * grid.height
    assert slam.map.tile_count * TILE_CELLS**2 < 0.7 * box_cells


def plain_loop() -> np.ndarray:
    """A 20 m x 10 m corridor ring with plain walls but for a cluttered stretch at the start
    (with a 3.5 m lidar a scan matcher drifts along the plain corridors; the start is
    recognisable)."""
    parts = box(-1.0, -1.0, 19.0, 9.0) + box(0.6, 0.6, 17.4, 7.4)
    rng = np.random.default_rng(3)
    for x in np.arange(-0.5, 4.5, 0.7):
        size = float(rng.uniform(0.12, 0.3))
        parts += box(float(x), 0.6 - size, float(x) + size, 0.6)
        parts += box(float(x) + 0.3, -1.0, float(x) + 0.3 + size, -1.0 + size)
    return segments_array(parts)


@pytest.fixture(scope="module")
def loop_run() -> SyntheticRun:
    route = [(-0.2, -0.2), (18.2, -0.2), (18.2, 8.2), (-0.2, 8.2), (-0.2, -0.2), (4.0, -0.2)]
    return drive(
        plain_loop(),
        route,
        speed_m_s=1.0,
        max_range_m=3.5,
        odom_scale_error=0.015,
        odom_heading_drift=0.01,
    )


def test_closing_the_loop_removes_the_drift(loop_run: SyntheticRun) -> None:
    open_loop = GraphSlam(
        CONFIG.with_overrides({"graph.loop_radius_m": "0"}), initial_pose=loop_run.truth[0]
    )
    before = run_slam(open_loop, loop_run)[-1]
    slam = GraphSlam(CONFIG, initial_pose=loop_run.truth[0])
    after = run_slam(slam, loop_run)[-1]
    truth = loop_run.truth[-1]
    assert error_m(before, truth) >= 0.20
    assert slam.stats.loop_closures >= 1
    assert error_m(after, truth) <= 0.03


def test_same_input_same_run(loop_run: SyntheticRun) -> None:
    short = SyntheticRun(loop_run.scans[:200], loop_run.odometry[:200], loop_run.truth[:200])
    first = GraphSlam(CONFIG, initial_pose=short.truth[0])
    again = GraphSlam(CONFIG, initial_pose=short.truth[0])
    assert run_slam(first, short) == run_slam(again, short)
    assert np.array_equal(first.occupancy_grid().cells, again.occupancy_grid().cells)


def twin_corridors() -> np.ndarray:
    """Two identical corridors along x, 3 m apart (y = 0 and y = 3), doors in the same places
    (walls off the cell boundaries, as real walls are)."""
    parts = corridor(0.011, 12.0, 0.011, 1.6) + corridor(0.011, 12.0, 3.011, 1.6)
    return segments_array(parts)


def render(poses: list[Pose2D], world: np.ndarray, cell_m: float) -> TiledMap:
    target = TiledMap(cell_m)
    for pose in poses:
        scan = scan_at(world, pose, max_range_m=4.0)
        hit = scan.ranges_m > 0
        x = scan.ranges_m[hit] * np.cos(scan.thetas_rad[hit] + pose.theta) + pose.x
        y = scan.ranges_m[hit] * np.sin(scan.thetas_rad[hit] + pose.theta) + pose.y
        n = int(hit.sum())
        target.insert_rays(
            np.full(n, pose.x),
            np.full(n, pose.y),
            x,
            y,
            np.ones(n, bool),
            hole_width_m=0.1,
            quality=90,
            free_quality=22,
        )
    return target


def hits_of(world: np.ndarray, pose: Pose2D) -> tuple[np.ndarray, np.ndarray]:
    scan = scan_at(world, dataclasses.replace(pose, x=pose.x, y=pose.y), max_range_m=4.0)
    hit = scan.ranges_m > 0
    return scan.ranges_m[hit] * np.cos(scan.thetas_rad[hit]), scan.ranges_m[hit] * np.sin(
        scan.thetas_rad[hit]
    )


def test_a_false_loop_between_identical_corridors_is_rejected() -> None:
    world = twin_corridors()
    config = GraphConfig()
    both = render(
        [Pose2D(x, y) for x in np.arange(1.0, 11.0, 0.5) for y in (0.0, 3.0)], world, 0.025
    )
    here = Pose2D(6.1, 3.0, 0.0)
    hits = hits_of(world, here)
    # The robot is in the north corridor; its estimate drifted to between the two. A window
    # wide enough to reach both finds two equally good places: ambiguous, rejected.
    match, verdict = verify_loop(both, hits, (6.1, 1.4, 0.0), Window(2.0, 0.1), config)
    assert match is None and verdict == "ambiguous"
    # A map of the south corridor only (an old pass there): the north scan, at its (right)
    # estimate, fits nothing there and is rejected too.
    south = render([Pose2D(x, 0.0) for x in np.arange(1.0, 11.0, 0.5)], world, 0.025)
    match, verdict = verify_loop(south, hits, (6.1, 3.0, 0.0), Window(0.4, 0.1), config)
    assert match is None and verdict in ("poor", "ambiguous")
    # The true loop: the same scan against a map of the north corridor is accepted, in place.
    north = render([Pose2D(x, 3.0) for x in np.arange(1.0, 11.0, 0.5)], world, 0.025)
    match, verdict = verify_loop(north, hits, (6.25, 3.08, 0.02), Window(0.4, 0.1), config)
    assert verdict == "accepted" and match is not None
    assert abs(match.x_m - here.x) < 0.02 and abs(match.y_m - here.y) < 0.02


def test_a_robot_standing_still_is_not_matched_until_it_moves_or_a_while_passed() -> None:
    """Standing still (odometry unchanged), scans go unmatched: the pose is odometry's and
    the map is not touched; every `still_rematch_s` one scan is matched; motion matches."""
    world = segments_array(box(-2.0, -1.5, 2.0, 1.5) + box(0.5, 0.3, 0.8, 0.6))
    slam = GraphSlam(CONFIG)
    odom = Pose2D(0.0, 0.0, 0.0)
    t = 0.0
    for _ in range(slam.config.graph.still_after_scans):  # the first map: every scan matched
        t += 0.125
        slam.update(scan_at(world, dataclasses.replace(odom, t=t)), dataclasses.replace(odom, t=t))
    assert slam.stats.processed == slam.config.graph.still_after_scans
    processed, revision = slam.stats.processed, slam.map_revision()
    period_s = slam.config.graph.still_rematch_s
    for _ in range(int(period_s / 0.125) - 1):  # standing still for just under the period
        t += 0.125
        pose = slam.update(scan_at(world, Pose2D(0, 0, 0, t)), Pose2D(0, 0, 0, t))
        assert math.hypot(pose.x, pose.y) < 0.01
    assert slam.stats.processed == processed and slam.stats.still >= int(period_s / 0.125) - 1
    assert slam.map_revision() == revision
    t += 0.25  # the period is over: one scan is matched again
    slam.update(scan_at(world, Pose2D(0, 0, 0, t)), Pose2D(0, 0, 0, t))
    assert slam.stats.processed == processed + 1
    t += 0.125  # the robot moves 5 cm: matched
    moved = Pose2D(0.05, 0.0, 0.0, t)
    pose = slam.update(scan_at(world, moved), moved)
    assert slam.stats.processed == processed + 2 and pose.x == pytest.approx(0.05, abs=0.01)
