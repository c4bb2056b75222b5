"""The node's real-time policy, stepped with a fake wall clock (no LCM)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from slam_synthetic import static_scan

from botlab.types import LidarScan, OccupancyGrid, Pose2D
from server.slam.config import MAEBOT_NODE
from server.slam.service import ServiceConfig, SlamService

CONFIG = dataclasses.replace(MAEBOT_NODE, map_size_pixels=400, map_size_meters=10.0)


def service(**kwargs: object) -> SlamService:
    return SlamService(CONFIG, ServiceConfig(**kwargs), initial_pose=Pose2D())  # type: ignore[arg-type]


def test_only_the_newest_scan_is_processed_and_stale_ones_are_counted() -> None:
    svc = service()
    for k in range(4):
        svc.on_odometry(Pose2D(t=1.0 + 0.1 * k))
    for k in range(3):
        svc.on_scan(static_scan(0.0, 0.0, 0.0, 1.0 + 0.1 * k), now_s=0.0)
    out = svc.step(now_s=0.0)
    assert out.pose is not None and out.pose.t == 1.2
    assert svc.counters.stale_dropped == 2 and svc.slam.stats.processed == 1
    assert svc.step(now_s=0.01).pose is None  # nothing waiting


def test_a_scan_waits_briefly_for_odometry_that_reaches_its_time() -> None:
    svc = service(odometry_wait_s=0.05)
    svc.on_odometry(Pose2D(t=1.0))
    svc.on_scan(static_scan(0.0, 0.0, 0.0, 1.1), now_s=10.0)
    assert svc.step(now_s=10.01).pose is None
    svc.on_odometry(Pose2D(t=1.12))
    assert svc.step(now_s=10.02).pose is not None


def test_without_odometry_the_scan_is_processed_anyway() -> None:
    svc = service()
    svc.on_scan(static_scan(0.0, 0.0, 0.0, 1.0), now_s=0.0)
    assert svc.step(now_s=0.0).pose is not None


def test_map_and_status_are_paced_by_wall_time() -> None:
    svc = service(map_period_s=1.0, status_period_s=1.0)
    first = svc.step(now_s=0.0)
    assert first.grid is not None and first.status == ("full_slam", "")
    svc.on_scan(static_scan(0.0, 0.0, 0.0, 1.0), now_s=0.1)
    assert svc.step(now_s=0.5).grid is None
    later = svc.step(now_s=1.05)
    assert later.grid is not None and later.status is not None


def test_published_map_is_merged_to_the_mbot_cell_size() -> None:
    svc = SlamService(MAEBOT_NODE, ServiceConfig(map_publish_cell_m=0.025))
    grid = svc.step(now_s=0.0).grid
    assert grid is not None and grid.cell_size_m == 0.025 and grid.width == 800


def test_empty_scans_and_bad_odometry_are_dropped_and_counted() -> None:
    svc = service()
    svc.on_scan(LidarScan(1.0, np.zeros(0), np.zeros(0), np.zeros(0)), now_s=0.0)
    svc.on_odometry(Pose2D(float("nan"), 0.0, 0.0, 1.0))
    svc.on_odometry(Pose2D(t=2.0))
    svc.on_odometry(Pose2D(t=2.0))  # repeated
    svc.on_odometry(Pose2D(t=1.5))  # out of order
    assert svc.counters.empty_dropped == 1 and svc.counters.odometry_rejected == 3


def test_reset_switches_mode_and_refuses_what_it_cannot_do() -> None:
    svc = service()
    svc.on_scan(static_scan(0.0, 0.0, 0.0, 1.0), now_s=0.0)
    svc.step(now_s=0.0)
    assert svc.on_reset(0, None, "", retain_pose=True)
    assert svc.slam.mode == "mapping_only" and np.all(svc.slam.occupancy_grid().cells == 0)
    assert not svc.on_reset(2, None, "missing.yaml", retain_pose=True)  # no map to localize on
    assert not svc.on_reset(7, None, "", retain_pose=True)
    grid = OccupancyGrid(np.full((400, 400), -127, np.int8), -5.0, -5.0, 0.025)
    assert svc.on_reset(2, grid, "/maps/lab.yaml", retain_pose=False)
    assert svc.slam.mode == "localization_only" and svc.map_path == "/maps/lab.yaml"
    assert svc.counters.resets == 2 and svc.counters.reset_errors == 2
    assert svc.step(now_s=5.0).status == ("localization_only", "/maps/lab.yaml")


@pytest.mark.parametrize("method", ["graph", "rmhc"])
def test_an_unchanged_map_is_sent_again_only_after_the_keepalive(method: str) -> None:
    config = CONFIG.with_overrides({"method": method})
    svc = SlamService(
        config, ServiceConfig(map_period_s=1.0, map_keepalive_s=5.0), initial_pose=Pose2D()
    )
    svc.on_odometry(Pose2D(t=1.0))
    svc.on_scan(static_scan(0.0, 0.0, 0.0, 1.0), now_s=0.0)
    assert svc.step(now_s=0.0).grid is not None
    sent = [now for now in np.arange(1.0, 7.0, 0.25) if svc.step(now_s=now).grid is not None]
    assert sent == [5.0]  # nothing new came in: the same map once, after the keepalive
    for k in range(1, 11):  # it drives 0.5 m in 1 s of bot time, a scan every 5 cm
        svc.on_odometry(Pose2D(0.05 * k, 0.0, 0.0, t=1.0 + 0.1 * k))
        svc.on_scan(static_scan(0.05 * k, 0.0, 0.0, 1.0 + 0.1 * k), now_s=6.9)
        assert svc.step(now_s=6.9).pose is not None
    assert svc.step(now_s=7.0).grid is not None  # the map changed: sent before the keepalive
