"""The dashboard's replay at the server: a recording played into a replay state beside the live
one. Seeks show the recorded state at that time (scan, map, poses, trajectories, wheels), the
live state and bus are untouched, control is refused (409) while a recording is open, and the
live view comes back on close."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from replay_helpers import (
    CORRECTION_RAD,
    MAP_SHAPE,
    SPEED_M_S,
    TRUTH_OFFSET_M,
    latest_map_index,
    latest_scan_index,
    map_cells,
    room_ranges_m,
    write_drive,
)
from server_helpers import Recorder, wait_for

from botlab import codec
from botlab.bus import Bus
from botlab.codec import pose_to_lcm
from botlab.recording.timeline import Timeline
from botlab.types import Pose2D
from lcmtypes import twist2D_t
from server.core.config import Settings
from server.wire.protocol import parse_map_frame

DURATION_S = 4.0


@pytest.fixture
def recording(settings: Settings) -> str:
    folder = settings.recordings_folder()
    folder.mkdir(parents=True)
    write_drive(folder / "drive.lcm", DURATION_S)
    return "drive.lcm"


def frames_until_quiet(ws: Any, until: Any, limit: int = 400) -> list[Any]:
    """Frames (text parsed, binary as (header, cells)) up to the first satisfying `until`."""
    seen: list[Any] = []
    for _ in range(limit):
        message = ws.receive()
        text = message.get("text")
        frame = json.loads(text) if text is not None else parse_map_frame(message["bytes"])
        seen.append(frame)
        if until(frame):
            return seen
    raise AssertionError(f"not received in {limit} frames: {seen[-5:]}")


def after_last_hello(frames: list[Any]) -> list[Any]:
    k = max(i for i, f in enumerate(frames) if isinstance(f, dict) and f["type"] == "hello")
    return frames[k:]


def snapshot_after_seek(ws: Any, t_s: float | None) -> dict[str, Any]:
    """The view a client is given after a seek to `t_s` (None: after the replay closed): the
    frames from the new `hello` up to the `replay` frame that says so, by type."""

    def done(f: Any) -> bool:
        if not (isinstance(f, dict) and f["type"] == "replay"):
            return False
        return not f["open"] if t_s is None else f["open"] and f["t_s"] == pytest.approx(t_s)

    frames = frames_until_quiet(ws, done)
    view: dict[str, Any] = {}
    for frame in after_last_hello(frames):
        if isinstance(frame, tuple):
            view.setdefault(frame[0]["layer"], []).append(frame)
        elif frame["type"] in ("pose", "trajectory"):
            view.setdefault(frame["type"], {})[frame["source"]] = frame
        else:
            view[frame["type"]] = frame
    return view


def seek(client: TestClient, t_s: float) -> dict[str, Any]:
    response = client.patch("/api/replay", json={"t_s": t_s})
    assert response.status_code == 200, response.text
    body: dict[str, Any] = response.json()
    return body


def test_a_seek_shows_the_recorded_state_at_that_time(client: TestClient, recording: str) -> None:
    with client.websocket_connect("/ws") as ws:
        opened = client.post("/api/replay", json={"name": recording})
        assert opened.status_code == 201, opened.text
        assert opened.json()["open"] and opened.json()["duration_s"] == pytest.approx(
            DURATION_S, abs=0.01
        )
        for t_s in (2.3, 0.9, 3.6, 0.2):  # forwards and backwards
            assert seek(client, t_s)["t_s"] == pytest.approx(t_s)
            view = snapshot_after_seek(ws, t_s)
            assert view["status"]["replay"] is True
            scan = view["scan"]
            k = latest_scan_index(t_s)
            assert scan["t"] == pytest.approx(k / 8)
            np.testing.assert_allclose(
                scan["ranges_m"], room_ranges_m(SPEED_M_S * k / 8), atol=1e-3
            )
            # drawn at the pose shown when it came: the SLAM pose of the scan before it
            assert scan["pose"]["x"] == pytest.approx(SPEED_M_S * max(0, k - 1) / 8, abs=1e-6)
            odometry = view["pose"]["odometry"]["pose"]
            assert odometry["t"] == pytest.approx(int(t_s * 50 + 1e-6) / 50)
            assert odometry["x"] == pytest.approx(SPEED_M_S * odometry["t"], abs=1e-6)
            # truth in the map frame: aligned on the first SLAM pose
            truth = view["pose"]["truth"]["pose"]
            assert truth["x"] == pytest.approx(SPEED_M_S * truth["t"], abs=1e-4)
            points = view["trajectory"]["odometry"]["points"]
            assert points[-1][0] <= t_s and points[0][0] == 0.0
            m = latest_map_index(t_s)
            m = 0 if m is None else m  # before the first map: the first map, not none
            header, cells = view["map"][-1]
            assert header["full"] and header["t"] == pytest.approx(m + 0.5)
            grid = np.frombuffer(cells, dtype=np.int8).reshape(MAP_SHAPE)
            np.testing.assert_array_equal(grid, map_cells(m))  # that moment's map only
            assert view["replay"]["map_at_t"]
            assert view["replay"]["first_map_s"] == pytest.approx(0.5, abs=0.001)
            assert "nodes" in view and "alerts" in view  # the server's own facts, live


def test_the_replay_state_keeps_the_last_wheel_samples_and_statuses(
    client: TestClient, recording: str, settings: Settings
) -> None:
    client.post("/api/replay", json={"name": recording, "t_s": 2.001})
    stage = client.app.state.runtime.replay.stage()  # type: ignore[attr-defined]
    with stage.state.lock:
        wheels = list(stage.state.wheels)
        status = stage.state.status
    assert wheels[-1].t == pytest.approx(2.0) and len(wheels) == 101  # 50 Hz since 0
    with Timeline(settings.recordings_folder() / recording) as timeline:  # as the codec has them
        headers = timeline.last_headers("WHEEL_TELEMETRY", 2.001, 101)
        expected = [codec.WHEEL_TELEMETRY.decode(timeline.read(h).data) for h in headers]
    assert wheels == expected
    assert status.slam is not None and status.replay
    assert stage.state.goal is None


def test_a_seek_long_after_the_start_counts_no_good_wheel_sample_as_bad(
    client: TestClient, settings: Settings
) -> None:
    folder = settings.recordings_folder()
    folder.mkdir(parents=True)
    write_drive(folder / "long.lcm", 20.0)  # 50 Hz wheel samples: more than the 12 s shown
    assert client.post("/api/replay", json={"name": "long.lcm", "t_s": 19.0}).status_code == 201
    stage = client.app.state.runtime.replay.stage()  # type: ignore[attr-defined]
    assert stage.bus.stats["WHEEL_TELEMETRY"].dropped == 0
    with stage.state.lock:
        wheels = list(stage.state.wheels)
    assert wheels[-1].t == pytest.approx(19.0, abs=0.03)
    assert wheels[-1].t - wheels[0].t == pytest.approx(12.0, abs=0.03)  # the window shown


def test_playing_reaches_the_end_and_never_sends_a_command(
    client: TestClient, recording: str, recorder: Recorder
) -> None:
    sent = recorder.listen("MBOT_VEL_CMD", twist2D_t)
    odometry = recorder.listen("MBOT_ODOMETRY", twist2D_t)
    client.post("/api/replay", json={"name": recording, "t_s": 2.5})
    body = client.patch("/api/replay", json={"playing": True, "speed": 8.0}).json()
    assert body["playing"] and body["speed"] == 8.0
    done = wait_for(lambda: (r := client.get("/api/replay").json())["playing"] is False and r)
    assert done["t_s"] == pytest.approx(DURATION_S, abs=0.01)
    stage = client.app.state.runtime.replay.stage()  # type: ignore[attr-defined]
    assert stage.state.scan.t == pytest.approx(DURATION_S)
    assert stage.state.poses["odometry"].x == pytest.approx(SPEED_M_S * DURATION_S)
    assert stage.dropped_commands >= 1  # the log's MBOT_VEL_CMD were dropped ...
    assert sent == [] and odometry == []  # ... and nothing of the replay reached the bus
    state = client.get("/api/state").json()
    assert state["pose"] is None and state["replay"] is True  # the live state: no replayed pose


def assert_on_the_corrected_heading(points: list[list[float]]) -> None:
    """SLAM trace points (t, x, y, theta) where the loop closure put the drive: along
    CORRECTION_RAD from the origin, at 0.1 m/s."""
    rows = np.array(points)
    expected_x = SPEED_M_S * rows[:, 0] * np.cos(CORRECTION_RAD)
    np.testing.assert_allclose(rows[:, 1], expected_x, atol=1e-5)
    np.testing.assert_allclose(rows[:, 2], rows[:, 1] * np.tan(CORRECTION_RAD), atol=1e-5)
    np.testing.assert_allclose(rows[:, 3], CORRECTION_RAD, atol=1e-5)


def test_a_recorded_loop_closure_redraws_the_slam_trace_when_seeked_and_played(
    client: TestClient, settings: Settings
) -> None:
    folder = settings.recordings_folder()
    folder.mkdir(parents=True)
    write_drive(folder / "closed.lcm", 3.0, corrected_at_s=2.0)
    with client.websocket_connect("/ws") as ws:
        assert client.post("/api/replay", json={"name": "closed.lcm", "t_s": 2.5}).is_success
        points = snapshot_after_seek(ws, 2.5)["trajectory"]["slam"]["points"]
        assert points[0][0] == 0.0 and 2.25 <= points[-1][0] <= 2.5  # a point per 2 cm
        assert_on_the_corrected_heading(points)  # also the poses before the closure
        seek(client, 1.5)  # before it: the trace as first estimated, along x
        before = snapshot_after_seek(ws, 1.5)["trajectory"]["slam"]["points"]
        assert 1.25 <= before[-1][0] <= 1.5 and {p[2] for p in before} == {0.0}
        client.patch("/api/replay", json={"playing": True, "speed": 8.0})
        frames = frames_until_quiet(ws, lambda f: isinstance(f, dict) and f["type"] == "trajectory")
        played = frames[-1]
        assert (played["source"], played["reason"]) == ("slam", "corrected")
        assert played["points"][-1][0] == pytest.approx(2.0)
        assert_on_the_corrected_heading(played["points"])


def test_control_is_refused_while_replaying_and_stop_is_not(
    client: TestClient, recording: str, recorder: Recorder
) -> None:
    stops = recorder.listen("MBOT_VEL_CMD", twist2D_t)
    client.post("/api/replay", json={"name": recording})
    refused = {
        "/api/goal": {"x": 0.5, "y": 0.0},
        "/api/missions": {"kind": "explore"},
        "/api/velocity": {"vx": 0.2, "wz": 0.0},
        "/api/motion": {"forward_m": 1.0, "speed": 0.2},
        "/api/pose": {"x": 0.0, "y": 0.0, "theta": 0.0},
    }
    for path, body in refused.items():
        response = client.post(path, json=body)
        assert response.status_code == 409, (path, response.text)
        assert "replaying drive.lcm" in response.json()["detail"]
    assert client.post("/api/stop").status_code == 200  # stopping always works
    assert recorder.wait("MBOT_VEL_CMD")[-1].vx == 0.0
    with client.websocket_connect("/ws") as ws:  # a client joining during the replay ...
        view = snapshot_after_seek(ws, 0.0)
        assert view["status"]["replay"] and view["pose"]["odometry"]["pose"]["t"] == 0.0
        ws.send_text(json.dumps({"type": "velocity", "vx": 0.2, "wz": 0.0}))
        error = frames_until_quiet(ws, lambda f: isinstance(f, dict) and f["type"] == "error")
        assert "refused" in error[-1]["message"] and "replaying" in error[-1]["message"]
    assert all(s.vx == 0.0 for s in stops)

    closed = client.delete("/api/replay").json()
    assert closed["open"] is False
    assert client.post("/api/velocity", json={"vx": 0.2, "wz": 0.0}).status_code == 202
    assert client.get("/api/state").json()["replay"] is False


def test_opening_is_refused_while_a_mission_runs(client: TestClient, recording: str) -> None:
    assert client.post("/api/goal", json={"x": 1.0, "y": 0.0}).status_code == 202
    response = client.post("/api/replay", json={"name": recording})
    assert response.status_code == 409 and "mission" in response.json()["detail"]
    client.post("/api/stop")
    assert client.post("/api/replay", json={"name": recording}).status_code == 201


def test_closing_brings_the_live_view_back(
    client: TestClient, recording: str, publisher: Bus
) -> None:
    publisher.publish("MBOT_ODOMETRY", pose_to_lcm(Pose2D(7.0, 7.0, 0.0, 1.0)))
    wait_for(lambda: client.get("/api/state").json()["pose"])
    with client.websocket_connect("/ws") as ws:
        client.post("/api/replay", json={"name": recording, "t_s": 1.0})
        view = snapshot_after_seek(ws, 1.0)
        assert view["pose"]["odometry"]["pose"]["x"] == pytest.approx(0.1)
        publisher.publish("MBOT_ODOMETRY", pose_to_lcm(Pose2D(8.0, 8.0, 0.0, 2.0)))
        wait_for(lambda: client.get("/api/state").json()["pose"]["x"] == 8.0)  # live goes on
        client.delete("/api/replay")
        view = snapshot_after_seek(ws, None)
        assert view["status"]["replay"] is False
        assert view["pose"]["odometry"]["pose"]["x"] == 8.0
        assert "scan" not in view  # the live state never had the replay's scan


def test_replay_requests_that_cannot_be_carried_out(client: TestClient, recording: str) -> None:
    assert client.patch("/api/replay", json={"playing": True}).status_code == 409
    assert client.post("/api/replay", json={"name": "nope.lcm"}).status_code == 404
    assert client.post("/api/replay", json={"name": "../x"}).status_code == 422
    client.post("/api/replay", json={"name": recording})
    assert client.patch("/api/replay", json={"t_s": 99.0}).status_code == 422
    assert client.patch("/api/replay", json={"speed": 16}).status_code == 422
    assert client.patch("/api/replay", json={"t_s": -1}).status_code == 422
    assert client.delete(f"/api/recordings/{recording}").status_code == 409
    client.delete("/api/replay")
    assert client.delete(f"/api/recordings/{recording}").status_code == 204


def test_truth_far_from_the_map_frame_is_aligned(tmp_path: Path) -> None:
    from server.recording.replay_index import PoseHistory

    path = write_drive(tmp_path / "d.lcm", 2.0)
    with Timeline(path) as timeline:
        history = PoseHistory(timeline.trajectory_arrays())
        at = history.at(timeline.timestamp_us(1.5))
    raw = at.alignment.on_truth(Pose2D(1.0 + TRUTH_OFFSET_M, 0.0, 0.0, 9.0))
    assert raw.x == pytest.approx(1.0, abs=1e-4)  # world x - 1 m = map x
    assert at.poses["truth"].x == pytest.approx(SPEED_M_S * at.poses["truth"].t, abs=1e-4)


def test_bad_messages_in_a_recording_are_dropped_and_counted(
    client: TestClient, settings: Settings
) -> None:
    from replay_helpers import T0_US

    from botlab.recording.eventlog import EventLogReader, write_log

    folder = settings.recordings_folder()
    folder.mkdir(parents=True)
    write_drive(folder / "base.lcm", 2.0)
    with EventLogReader(folder / "base.lcm") as reader:
        events = [(e.timestamp_us, e.channel, e.data) for e in reader.events()]
    nan_pose = pose_to_lcm(Pose2D(float("nan"), 0.0, 0.0, 1.2495)).encode()
    events += [
        (T0_US + 1_240_000, "LIDAR", b"\x00\x01 not a scan"),
        (T0_US + 1_100_000, "SLAM_MAP", b"garbage"),
        (T0_US + 1_249_500, "MBOT_ODOMETRY", nan_pose),
        (T0_US + 1_300_000, "SOMETHING_ELSE", b"\xff" * 5),
        (T0_US + 1_245_000, "WHEEL_TELEMETRY", b"\x00" * 48),  # the right size, no type
    ]
    write_log(folder / "bad.lcm", events)
    assert client.post("/api/replay", json={"name": "bad.lcm", "t_s": 1.25}).status_code == 201
    stage = client.app.state.runtime.replay.stage()  # type: ignore[attr-defined]
    dropped = {name: s.dropped for name, s in stage.bus.stats.items() if s.dropped}
    assert dropped == {"LIDAR": 1, "SLAM_MAP": 1, "WHEEL_TELEMETRY": 1}  # latest were bad ...
    assert stage.state.scan.t == pytest.approx(1.125)  # ... and the one before it is shown
    assert stage.state.map is not None and stage.state.map.t == pytest.approx(0.5)
    odometry = stage.state.poses["odometry"]
    assert odometry.t == pytest.approx(1.24) and np.isfinite(odometry.x)  # the NaN one skipped
    body = client.patch("/api/replay", json={"playing": True, "speed": 8.0}).json()
    assert body["playing"]
    done = wait_for(lambda: (r := client.get("/api/replay").json())["playing"] is False and r)
    assert done["t_s"] == pytest.approx(2.0, abs=0.01)
    stage = client.app.state.runtime.replay.stage()  # type: ignore[attr-defined]
    assert stage.state.scan.t == pytest.approx(2.0)  # good messages after the bad ones went on
