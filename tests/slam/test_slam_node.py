"""The SLAM node over LCM (own multicast port, ttl=0)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pytest
from slam_synthetic import static_scan

from botlab import channels
from botlab.bus import Bus
from botlab.codec import grid_from_lcm, pose_from_lcm, pose_to_lcm, scan_to_lcm
from botlab.types import OccupancyGrid, Pose2D
from lcmtypes import mbot_slam_reset_t, occupancy_grid_t, pose2D_t, slam_status_t
from server.slam import node as slam_node
from server.slam.mapio import write_map


def make_node(url: str, *extra: str) -> slam_node.SlamNode:
    parser = argparse.ArgumentParser()
    slam_node.configure(parser)
    args = parser.parse_args(
        [
            "--lcm-url",
            url,
            "--param",
            "map_size_pixels=400",
            "--param",
            "map_size_meters=10",
            *extra,
        ]
    )
    return slam_node.SlamNode(Bus(url), slam_node.build_service(args))


def spin_until(node: slam_node.SlamNode, peer: Bus, done: object, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not done():  # type: ignore[operator]
        node.spin_once(0.01)
        peer.handle_pending(0.0)


def test_node_publishes_pose_map_and_status_and_counts_malformed(lcm_url: str) -> None:
    node = make_node(lcm_url, "--odom-origin", "0", "0", "0")
    peer = Bus(lcm_url)
    poses: list[Pose2D] = []
    grids: list[OccupancyGrid] = []
    statuses: list[int] = []
    peer.subscribe(channels.SLAM_POSE, pose2D_t, lambda m: poses.append(pose_from_lcm(m)))
    peer.subscribe(channels.SLAM_MAP, occupancy_grid_t, lambda m: grids.append(grid_from_lcm(m)))
    peer.subscribe(channels.SLAM_STATUS, slam_status_t, lambda m: statuses.append(m.slam_mode))
    peer.publish_bytes(channels.LIDAR, b"\x01not a lidar_t")
    peer.publish_bytes(channels.MBOT_ODOMETRY, b"")
    for k in range(5):
        t = 1.0 + 0.125 * k
        peer.publish(channels.MBOT_ODOMETRY, pose_to_lcm(Pose2D(t=t)))
        peer.publish(channels.LIDAR, scan_to_lcm(static_scan(0.0, 0.0, 0.0, t)))
        spin_until(node, peer, lambda n=k: len(poses) > n)
    spin_until(node, peer, lambda: statuses and any((g.cells > 0).any() for g in grids))
    assert len(poses) == 5 and all(abs(p.x) < 0.03 and abs(p.y) < 0.03 for p in poses)
    assert grids[-1].cell_size_m == pytest.approx(0.025) and (grids[-1].cells > 0).any()
    assert statuses[-1] == mbot_slam_reset_t.FULL_SLAM
    assert node.bus.stats[channels.LIDAR].decode_errors == 1
    assert node.bus.stats[channels.MBOT_ODOMETRY].decode_errors == 1
    node.bus.stop()
    peer.stop()


def test_reset_message_switches_to_localization_on_a_map_file(lcm_url: str, tmp_path: Path) -> None:
    cells = np.full((400, 400), -127, np.int8)
    cells[:, 300] = 127
    write_map(OccupancyGrid(cells, -5.0, -5.0, 0.025), tmp_path / "lab")
    node = make_node(lcm_url)
    peer = Bus(lcm_url)
    statuses: list[tuple[int, str]] = []
    peer.subscribe(
        channels.SLAM_STATUS, slam_status_t, lambda m: statuses.append((m.slam_mode, m.map_path))
    )
    reset = mbot_slam_reset_t()
    reset.slam_mode = mbot_slam_reset_t.LOCALIZATION_ONLY
    reset.slam_map_location = str(tmp_path / "lab.yaml")
    reset.retain_pose = False
    peer.publish(channels.MBOT_SYSTEM_RESET, reset)
    spin_until(node, peer, lambda: statuses and statuses[-1][0] == reset.LOCALIZATION_ONLY)
    assert statuses[-1] == (reset.LOCALIZATION_ONLY, str(tmp_path / "lab.yaml"))
    assert node.service.slam.occupancy_grid().cells[200, 300] > 100
    reset.slam_map_location = str(tmp_path / "missing.yaml")
    peer.publish(channels.MBOT_SYSTEM_RESET, reset)
    spin_until(node, peer, lambda: node.service.counters.reset_errors == 1)
    assert node.service.counters.reset_errors == 1
    node.bus.stop()
    peer.stop()


def test_node_command_runs_and_refuses_bad_settings(lcm_url: str) -> None:
    from botlab.cli import main

    assert main(["node", "slam", "--lcm-url", lcm_url, "--duration", "0.5"]) == 0
    assert main(["node", "slam", "--lcm-url", lcm_url, "--mode", "localization_only"]) == 2
    assert main(["node", "slam", "--lcm-url", lcm_url, "--param", "map_quality=0"]) == 2
