"""Truth is drawn in the map frame, whatever frame the simulator keeps it in."""

from __future__ import annotations

import math
import time

import pytest
from fastapi.testclient import TestClient

from botlab import channels as ch
from botlab.alignment import TruthAlignment
from botlab.bus import Bus
from botlab.codec import pose_to_lcm
from botlab.types import Pose2D
from lcmtypes import pose2D_t, sim_status_t

START = Pose2D(0.225, 0.225, 0.3)


def _close(a: Pose2D, b: Pose2D) -> bool:
    return math.dist((a.x, a.y), (b.x, b.y)) < 1e-9 and abs(a.theta - b.theta) < 1e-9


def test_truth_passes_unchanged_until_a_reference_arrives() -> None:
    align = TruthAlignment()
    assert _close(align.on_truth(Pose2D(1.0, 2.0, 0.5, 10.0)), Pose2D(1.0, 2.0, 0.5))


def test_odometry_at_the_start_defines_the_map_frame() -> None:
    align = TruthAlignment()
    align.on_truth(Pose2D(START.x, START.y, START.theta, 1.00))
    assert align.on_reference(Pose2D(0.0, 0.0, 0.0, 1.01), "odometry")
    # one metre forward along the start heading is (1, 0) in the map frame
    moved = START.compose(Pose2D(1.0, 0.0, 0.0))
    shown = align.on_truth(Pose2D(moved.x, moved.y, moved.theta, 5.0))
    assert _close(shown, Pose2D(1.0, 0.0, 0.0)) and shown.t == 5.0


def test_slam_overrides_odometry_but_not_the_reverse() -> None:
    align = TruthAlignment()
    align.on_truth(Pose2D(START.x, START.y, START.theta, 1.0))
    assert align.on_reference(Pose2D(0.0, 0.0, 0.0, 1.0), "odometry")
    # SLAM given the world start as its origin: its map frame is the world frame
    assert align.on_reference(Pose2D(START.x, START.y, START.theta, 1.0), "slam")
    assert not align.on_reference(Pose2D(0.0, 0.0, 0.0, 1.0), "odometry")
    assert _close(align.on_truth(Pose2D(2.0, 1.0, 0.1, 2.0)), Pose2D(2.0, 1.0, 0.1))


def test_poses_far_apart_in_time_are_not_paired() -> None:
    align = TruthAlignment(max_gap_s=0.03)
    align.on_truth(Pose2D(START.x, START.y, START.theta, 1.0))
    assert not align.on_reference(Pose2D(0.0, 0.0, 0.0, 1.5), "odometry")
    assert align.map_from_world is None
    align.reset()
    assert align.source is None


def test_the_server_reports_truth_in_the_map_frame(client: TestClient, publisher: Bus) -> None:
    def pose(x: float, y: float, theta: float, t: float) -> pose2D_t:
        return pose_to_lcm(Pose2D(x, y, theta, t))

    publisher.publish(ch.TRUE_POSE, pose(START.x, START.y, START.theta, 100.0))
    publisher.publish(ch.MBOT_ODOMETRY, pose(0.0, 0.0, 0.0, 100.0))
    ahead = START.compose(Pose2D(0.5, 0.0, 0.0))
    truth: dict[str, float] = {}
    for _ in range(100):
        publisher.publish(ch.TRUE_POSE, pose(ahead.x, ahead.y, ahead.theta, 101.0))
        truth = client.get("/api/state").json()["poses"].get("truth") or {}
        if abs(truth.get("x", 0.0) - 0.5) < 1e-3:
            break
        time.sleep(0.02)
    assert truth["x"] == pytest.approx(0.5, abs=1e-4)
    assert truth["y"] == pytest.approx(0.0, abs=1e-4)
    assert truth["theta"] == pytest.approx(0.0, abs=1e-4)


def test_sim_status_reaches_the_state(client: TestClient, publisher: Bus) -> None:
    msg = sim_status_t()
    msg.world, msg.collisions, msg.speed_factor = "maze", 3, 2.0
    msg.start = pose_to_lcm(START)
    sim: dict[str, object] = {}
    for _ in range(100):
        publisher.publish(ch.SIM_STATUS, msg)
        sim = client.get("/api/state").json().get("sim") or {}
        if sim:
            break
        time.sleep(0.02)
    assert sim["world"] == "maze" and sim["collisions"] == 3
