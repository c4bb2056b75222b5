"""State changes -> frames -> one client's outbox, without a socket (as foxglove's client-state
tests): what a joiner gets, what goes out at once, what the ticker throttles, and the alerts."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from botlab.bus import ChannelStats
from botlab.codes import GuidanceState, MotionKind, MotionState
from botlab.messages import GuidanceStatus, MotionStatus, WheelTelemetry
from botlab.types import LidarScan, OccupancyGrid, Pose2D
from server.core.config import Settings
from server.feed.broadcast import Broadcast
from server.feed.hub import Hub
from server.feed.outbox import MapUpdate, Outbox
from server.model.alerts import AlertLevel
from server.station.state import GroundState
from server.wire.protocol import NodeInfo


def drain(outbox: Outbox) -> list[Any]:
    """Pending frames, text ones parsed."""
    out = []
    while (frame := outbox.pop()) is not None:
        out.append(json.loads(frame) if isinstance(frame, str) else frame)
    return out


def types(frames: list[Any]) -> list[str]:
    return [f["type"] if isinstance(f, dict) else f"map:{f.layer}" for f in frames]


@pytest.fixture
def state() -> GroundState:
    return GroundState()


@pytest.fixture
def stats() -> dict[str, ChannelStats]:
    return {}


@pytest.fixture
def broadcast(state: GroundState, stats: dict[str, ChannelStats]) -> Broadcast:
    b = Broadcast(state, Hub(state), Settings(nodes=[], viser_enabled=False), stats)
    b.start()
    return b


def scan(t: float) -> LidarScan:
    return LidarScan(t, np.full(4, 1.5), np.linspace(0, 3, 4), np.zeros(4), np.zeros(4))


def test_a_joiner_gets_hello_then_the_state_with_the_map_last(
    state: GroundState, broadcast: Broadcast
) -> None:
    state.set_pose("odometry", Pose2D(0.5, 0.0, 0.0, 1.0))
    state.set_scan(scan(1.0))
    state.set_map(OccupancyGrid(np.zeros((4, 5), np.int8), 0.0, 0.0, 0.1))
    frames = drain(broadcast.connect())
    assert types(frames) == [
        "hello",
        "trajectory",
        "pose",
        "scan",
        "path",
        "goal",
        "nodes",
        "alerts",
        "status",
        "map:map",
    ]
    assert frames[3]["pose"]["x"] == 0.5  # the scan with the pose it was taken at
    assert frames[-1] == MapUpdate("map", True)


def test_changes_go_out_at_once_and_latest_wins(state: GroundState, broadcast: Broadcast) -> None:
    box = broadcast.connect()
    drain(box)
    state.set_scan(scan(1.0))
    state.set_scan(scan(2.0))  # replaces the unsent one
    state.set_goal(Pose2D(1.0, 2.0, 0.5, 3.0))
    frames = drain(box)
    assert types(frames) == ["scan", "goal"] and frames[0]["t"] == 2.0
    assert box.dropped == 1
    motion = MotionStatus(1.0, 4, MotionKind.FORWARD, MotionState.ACTIVE, 0.25, 0.75)
    state.set_motion(motion)
    state.set_motion(MotionStatus(1.1, 4, MotionKind.FORWARD, MotionState.ACTIVE, 0.25, 0.75))
    assert types(drain(box)) == ["motion"]  # a new time stamp alone is no change


def test_poses_wheels_and_status_wait_for_the_ticker(
    state: GroundState, broadcast: Broadcast
) -> None:
    box = broadcast.connect()
    drain(box)
    for i in range(5):
        state.set_pose("slam", Pose2D(0.1 * i, 0.0, 0.0, float(i)))
        wheels = WheelTelemetry(float(i), (0.2, 0.2), (0.1, 0.1), (0.3, 0.3), (0.0, 0.0))
        state.add_wheels(wheels)
    guidance = GuidanceStatus(GuidanceState.FOLLOWING, Pose2D(1.0, 1.0))
    state.update_status(guidance=guidance)
    assert drain(box) == []
    broadcast.flush_poses()
    broadcast.flush_wheels()
    broadcast.flush_status()
    frames = drain(box)
    assert types(frames) == ["pose", "wheels", "status"]
    assert frames[0]["pose"]["x"] == pytest.approx(0.4)  # only the latest pose
    assert [s["t"] for s in frames[1]["samples"]] == [0.0, 1.0, 2.0, 3.0, 4.0]  # every sample
    assert frames[2]["guidance"]["state"] == "following"
    for flush in (broadcast.flush_poses, broadcast.flush_wheels, broadcast.flush_status):
        flush()
    assert drain(box) == []  # nothing new: nothing sent


def test_alerts_go_out_on_each_visible_change_and_a_running_node_clears_its_crash(
    state: GroundState, broadcast: Broadcast, stats: dict[str, ChannelStats]
) -> None:
    box = broadcast.connect()
    drain(box)
    state.raise_alert("node:slam", AlertLevel.ERROR, "supervisor", "node slam crashed")
    frames = drain(box)
    assert types(frames) == ["alerts"]
    (alert,) = frames[0]["alerts"]
    assert (alert["key"], alert["level"], alert["active"]) == ("node:slam", "error", True)
    assert alert["acknowledged"] is False
    state.raise_alert("pose:slam", AlertLevel.WARNING, "server", "stale", repeat=False)
    state.raise_alert("pose:slam", AlertLevel.WARNING, "server", "stale", repeat=False)
    assert types(drain(box)) == ["alerts"]  # the same condition again shows nothing new
    state.set_nodes([NodeInfo("slam", "running", 42, 1, 0.5, -9)])
    frames = drain(box)
    assert types(frames) == ["alerts", "nodes"]
    crash = next(a for a in frames[0]["alerts"] if a["key"] == "node:slam")
    assert crash["active"] is False and crash["message"].endswith("running again")
    assert state.acknowledge_alert("node:slam") == 1
    frames = drain(box)
    assert types(frames) == ["alerts"] and frames[0]["alerts"][0]["acknowledged"] is True
    assert state.acknowledge_alert("node:slam") == 0 and drain(box) == []
    stats["LIDAR"] = ChannelStats(received=3, decode_errors=2)
    broadcast.flush_rates()
    frames = drain(box)
    assert types(frames) == ["rates"] and frames[0]["dropped"] == {"LIDAR": 2}


def test_a_trajectory_reset_tells_every_client(state: GroundState, broadcast: Broadcast) -> None:
    state.set_pose("slam", Pose2D(1.0, 0.0, 0.0, 1.0))
    box = broadcast.connect()
    drain(box)
    state.clear_trajectories()
    frames = drain(box)
    assert [(f["type"], f["source"], f["points"], f["reason"]) for f in frames] == [
        ("trajectory", s, [], "reset") for s in ("odometry", "slam", "truth")
    ]


def test_a_corrected_slam_trace_is_redrawn_by_every_client_and_a_joiner(
    state: GroundState, broadcast: Broadcast
) -> None:
    for i in range(11):  # 1 m along x, then SLAM finds it was 1 m along a 0.2 rad heading
        state.set_pose("slam", Pose2D(0.1 * i, 0.0, 0.0, 0.1 * i))
    box = broadcast.connect()
    drain(box)
    keyframes = np.array([(0.0, 0.0, 0.0, 0.2), (0.5, 0.5 * np.cos(0.2), 0.5 * np.sin(0.2), 0.2)])
    state.correct_trajectory("slam", keyframes)
    state.correct_trajectory("slam", keyframes)  # a second one before the client read
    frames = drain(box)
    assert [(f["type"], f["source"], f["reason"]) for f in frames] == [
        ("trajectory", "slam", "corrected")  # latest wins: one frame
    ]
    end = frames[0]["points"][-1]
    assert end[1:] == pytest.approx([np.cos(0.2), np.sin(0.2), 0.2], abs=1e-6)
    assert state.trajectories["slam"].corrections == 2
    state.set_pose("slam", Pose2D(1.1 * np.cos(0.2), 1.1 * np.sin(0.2), 0.2, 1.1))
    joined = [f for f in drain(broadcast.connect()) if f["type"] == "trajectory"]
    assert [(f["source"], f["reason"]) for f in joined] == [("slam", "connect")]
    assert joined[0]["points"][:-1] == frames[0]["points"]
    assert joined[0]["points"][-1][1] == pytest.approx(1.1 * np.cos(0.2), abs=1e-6)


def test_with_no_client_no_frame_is_built_and_a_joiner_still_gets_everything(
    state: GroundState, broadcast: Broadcast, stats: dict[str, ChannelStats]
) -> None:
    built: list[str] = []
    hub = broadcast.hub
    original, original_each = hub.broadcast, hub.broadcast_each
    hub.broadcast = lambda frame, key=None: built.append(str(key))  # type: ignore[method-assign]
    hub.broadcast_each = lambda build, key=None: built.append(str(key))  # type: ignore[method-assign]
    stats["LIDAR"] = ChannelStats(received=3)
    for i in range(3):
        state.set_pose("slam", Pose2D(0.1 * i, 0.0, 0.0, float(i)))
        state.set_scan(scan(float(i)))
        state.add_wheels(WheelTelemetry(float(i), (0.2, 0.2), (0.1, 0.1), (0.3, 0.3), (0, 0)))
    state.update_status(guidance=GuidanceStatus(GuidanceState.FOLLOWING, Pose2D(1.0, 1.0)))
    for flush in (broadcast.flush_poses, broadcast.flush_wheels, broadcast.flush_status):
        flush()
    broadcast.flush_rates()
    assert built == []  # nobody watching: nothing encoded
    hub.broadcast, hub.broadcast_each = original, original_each  # type: ignore[method-assign]
    frames = drain(broadcast.connect())
    by_type = {f["type"]: f for f in frames if isinstance(f, dict)}
    assert by_type["pose"]["pose"]["x"] == pytest.approx(0.2)
    assert by_type["scan"]["t"] == pytest.approx(2.0)
    assert by_type["status"]["guidance"]["state"] == "following"
    broadcast.flush_wheels()
    assert drain(broadcast.hub.clients[0]) == []  # no backlog of the wheels nobody saw
