"""The live node's growing map: a drive off the initial extent through `SlamService`, its
SLAM_MAP_TILES stream rebuilt by a listener (`TileMosaic`, as the ground station and the planner
keep it), and a planner on those tiles aiming beyond the known extent (no LCM, a stepped clock)."""

from __future__ import annotations

import math

import numpy as np
from slam_worlds import corridor, drive, segments_array

from botlab import codec
from botlab.codes import PlanCode
from botlab.codes import SlamMode as SlamModeCode
from botlab.maptiles import CellRect, TileMosaic
from botlab.types import Pose2D
from server.planning.config import PlannerConfig
from server.planning.session import PlannerSession
from server.slam.config import MAEBOT_NODE
from server.slam.service import ServiceConfig, SlamService

CONFIG = MAEBOT_NODE.with_overrides({"map_size_pixels": "400", "map_size_meters": "10"})
"""The node's settings with a 10 m initial square (5 m each side of the start)."""
SCAN_PERIOD_S = 0.125


def corridor_world() -> np.ndarray:
    """A corridor 2 m wide from x = -1 to 15 m along y = 0, open at its east end."""
    return segments_array([*corridor(-1.0, 15.0, 0.0, 2.0), (-1.0, -1.0, -1.0, 1.0)])


def occupied_centres(cells: np.ndarray, x0: float, y0: float, cell: float) -> np.ndarray:
    """(N, 2) world centres of the cells SLAM holds occupied, m."""
    rows, cols = np.nonzero(cells > 50)
    return np.column_stack((x0 + (cols + 0.5) * cell, y0 + (rows + 0.5) * cell))


def distance_to_segments(xy: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """(N,) distance of each point to the nearest segment (x0, y0, x1, y1), m."""
    a, b = segments[None, :, :2], segments[None, :, 2:]
    p = xy[:, None, :]
    ab = b - a
    s = np.clip(((p - a) * ab).sum(axis=2) / np.maximum((ab * ab).sum(axis=2), 1e-12), 0.0, 1.0)
    nearest = a + s[:, :, None] * ab
    return np.sqrt(((p - nearest) ** 2).sum(axis=2)).min(axis=1)


def test_a_drive_off_the_initial_extent_streams_the_growing_map() -> None:
    run = drive(corridor_world(), [(0.0, 0.0), (12.0, 0.0)], speed_m_s=0.8, odom_scale_error=0.04)
    svc = SlamService(CONFIG, ServiceConfig(), initial_pose=run.truth[0])
    mosaic = TileMosaic()
    planner = PlannerSession(cfg=PlannerConfig())
    errors, messages, now_s = [], 0, 0.0
    for scan, odom, truth in zip(run.scans, run.odometry, run.truth, strict=True):
        svc.on_odometry(odom)
        svc.on_scan(scan, now_s)
        out = svc.step(now_s)
        if out.pose is not None:
            errors.append(math.hypot(out.pose.x - truth.x, out.pose.y - truth.y))
            planner.on_slam_pose(out.pose, now_s)
        if out.tiles is not None:
            tiles = codec.MAP_TILES.decode(codec.MAP_TILES.encode(out.tiles))  # as on the bus
            mosaic.apply_tiles(tiles)
            planner.on_tiles(tiles, now_s)
            messages += 1
        now_s += SCAN_PERIOD_S
    for _ in range(20):  # tiles still waiting their turn go out
        now_s += SCAN_PERIOD_S
        out = svc.step(now_s)
        if out.tiles is not None:
            mosaic.apply_tiles(out.tiles)
            planner.on_tiles(out.tiles, now_s)
    assert len(errors) == len(run.scans) and max(errors) < 0.08
    assert messages >= len(run.scans) * SCAN_PERIOD_S / 0.5 * 0.8  # about 2 Hz while mapping

    # The listener's map is SLAM's whole map (SLAM_MAP), cell for cell, and reaches past the
    # initial 10 m square to the corridor's far walls.
    whole = svc.published_grid()
    cell = whole.cell_size_m
    assert math.isclose(mosaic.cell_size_m, cell, rel_tol=1e-6)
    col = round((whole.origin_x_m - mosaic.origin_x_m) / cell)
    row = round((whole.origin_y_m - mosaic.origin_y_m) / cell)
    copy = mosaic.crop(CellRect(col, row, whole.width, whole.height))
    np.testing.assert_array_equal(copy.cells, whole.cells)
    bounds = mosaic.known_bounds_m()
    assert bounds is not None and bounds[2] > 15.0 and bounds[0] < -0.9
    occupied_xy = occupied_centres(copy.cells, copy.origin_x_m, copy.origin_y_m, cell)
    near = distance_to_segments(occupied_xy, corridor_world()) <= 2 * cell
    assert near.mean() >= 0.95  # the walls are where the world's are
    assert occupied_xy[:, 0].max() > 14.0  # ... out to the corridor's far end

    # A goal 20 m past the corridor's open end, beyond the known map, is planned to through it.
    goal = Pose2D(bounds[2] + 20.0, 0.0)
    result = planner.on_request(goal, now_s)
    assert result.status.result == PlanCode.PLANNED, result.status.message
    assert "beyond the known map" in result.status.message
    xy = np.array([(p.x, p.y) for p in result.path])
    assert np.all(np.diff(xy[:, 0]) > 0)  # straight out of the corridor's open end
    assert np.all(np.abs(np.interp(np.arange(1.0, 15.0), xy[:, 0], xy[:, 1])) < 0.8)
    assert math.dist((xy[-1, 0], xy[-1, 1]), (goal.x, goal.y)) < 1e-6
    past = planner.on_request(Pose2D(bounds[2] + 60.0, 0.0), now_s)
    assert past.status.result == PlanCode.GOAL_OUTSIDE_MAP
    assert (
        "beyond the known map" in past.status.message and "max_goal_beyond_m" in past.status.message
    )


def test_a_late_listener_catches_up_and_a_reset_clears_the_tiles() -> None:
    run = drive(corridor_world(), [(0.0, 0.0), (4.0, 0.0)], speed_m_s=0.8)
    pacing = ServiceConfig(refresh_tiles_per_message=2)
    svc = SlamService(CONFIG, pacing, initial_pose=run.truth[0])
    early, late = TileMosaic(), TileMosaic()
    now_s = 0.0
    for scan, odom in zip(run.scans, run.odometry, strict=True):
        svc.on_odometry(odom)
        svc.on_scan(scan, now_s)
        out = svc.step(now_s)
        if out.tiles is not None:
            early.apply_tiles(out.tiles)
        now_s += SCAN_PERIOD_S
    held, counts = early.tile_count, []
    for _ in range(60):  # the late one joins now: unchanged tiles go out again, 2 a message
        now_s += SCAN_PERIOD_S
        out = svc.step(now_s)
        if out.tiles is not None:
            late.apply_tiles(out.tiles)
            early.apply_tiles(out.tiles)
            counts.append(late.tile_count)
    assert counts[0] <= 2 < held and counts[-1] == early.tile_count == held
    a, b = early.known_grid(), late.known_grid()
    assert a is not None and b is not None
    np.testing.assert_array_equal(a.cells, b.cells)

    generation = svc.tiles.generation
    assert svc.on_reset(SlamModeCode.FULL_SLAM, None, "", retain_pose=True)
    sent = []
    for _ in range(10):
        now_s += SCAN_PERIOD_S
        out = svc.step(now_s)
        if out.tiles is not None:
            sent.append(out.tiles)
    assert sent and sent[0].generation > generation and sent[0].cleared
    early.apply_tiles(sent[0])
    assert early.tile_count == len(sent[0]) < held  # the old map's tiles are gone at once
