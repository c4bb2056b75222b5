"""Bad input never breaks the server: issue 10's hostile numbers, oversized requests, a deep
websocket message, a failing background step, a taken port. Each is a regression test."""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from fastapi.testclient import TestClient
from server_helpers import Recorder, receive_errors, wait_for

from botlab import codec
from botlab.codec import channel_codec
from botlab.maptiles import POSE_LIMIT_M, RESTART_BELIEVED, TileMosaic
from botlab.messages import MapTiles
from lcmtypes import pose2D_t
from server.core.config import Settings

HOSTILE = ["NaN", "Infinity", "-Infinity", "1e999", "1e39", "-1e39"]
"""Raw JSON numbers: Python's JSON parser reads the first five as nan / inf; 1e39 is finite
but beyond float32, so LCM cannot encode it."""


def raw_post(client: TestClient, path: str, text: str) -> Any:
    return client.post(path, content=text.encode(), headers={"content-type": "application/json"})


def check_422(client: TestClient, response: Any) -> dict[str, Any]:
    """A 422 whose body is the OpenAPI's HTTPValidationError."""
    assert response.status_code == 422, response.text
    spec = client.get("/openapi.json").json()
    schema = {
        **spec["components"]["schemas"]["HTTPValidationError"],
        "components": spec["components"],
    }
    resolver_schema = json.loads(json.dumps(schema).replace("#/components/", "#/components/"))
    jsonschema.validate(response.json(), resolver_schema)
    body: dict[str, Any] = response.json()
    assert body["detail"] and all(item["msg"] for item in body["detail"])
    return body


@pytest.mark.parametrize("number", HOSTILE)
def test_hostile_numbers_are_422_with_a_reason_never_500(client: TestClient, number: str) -> None:
    bodies = {
        "/api/goal": f'{{"x": {number}, "y": 0.0}}',
        "/api/pose": f'{{"x": 0.0, "y": 0.0, "theta": {number}}}',
        "/api/velocity": f'{{"vx": {number}}}',
        "/api/missions": f'{{"waypoints": [{{"x": 0.5, "y": 0.5, "theta": {number}}}]}}',
        "/api/motion": f'{{"turn_rad": {number}}}',
        "/api/calibration": f'{{"c_left": {number}}}',
    }
    for path, text in bodies.items():
        body = check_422(client, raw_post(client, path, text))
        where = [".".join(map(str, item["loc"])) for item in body["detail"]]
        assert any(w.startswith("body") for w in where), (path, where)


def test_a_float32_overflow_waypoint_never_reaches_the_ticker(client: TestClient) -> None:
    refused = raw_post(client, "/api/missions", '{"waypoints": [{"x": 1e39, "y": 0.0}]}')
    check_422(client, refused)
    assert client.get("/api/missions").json() == []
    with client.websocket_connect("/ws") as ws:  # the tickers still send: a status comes
        kinds = [ws.receive_json()["type"]]
        while "status" not in kinds and len(kinds) < 15:
            kinds.append(ws.receive_json()["type"])
        assert "status" in kinds


def test_mission_and_waypoint_caps(settings: Settings, lcm_url: str) -> None:
    from server.app import create_app

    capped = settings.model_copy(update={"max_pending_missions": 3, "max_waypoints": 4})
    from server_helpers import authorized_client

    with authorized_client(create_app(capped)) as client:
        five = [{"x": 0.1 * i, "y": 0.0} for i in range(5)]
        too_many = client.post("/api/missions", json={"waypoints": five})
        assert too_many.status_code == 413 and "at most 4" in too_many.json()["detail"]
        one = {"waypoints": five[:1]}
        created = [client.post("/api/missions", json=one).status_code for _ in range(4)]
        assert created == [201] * 4  # one active, three pending
        full = client.post("/api/missions", json=one)
        check_422(client, full)
        assert "missions wait already" in full.json()["detail"][0]["msg"]
        big = client.post(
            "/api/goal",
            content=b"[" + b" " * 2_000_000 + b"]",
            headers={"content-type": "application/json"},
        )
        assert big.status_code == 413


def test_a_100000_deep_json_on_the_websocket_gets_an_error_frame(client: TestClient) -> None:
    with client.websocket_connect("/ws") as ws:
        ws.send_text("[" * 100_000 + "]" * 100_000)
        ws.send_text("[" * 30_000 + "]" * 30_000)  # under the size cap: the parser's depth
        messages = [e["message"] for e in receive_errors(ws, 2)]
        assert any("at most" in m for m in messages) and any("deeply" in m for m in messages)
        ws.send_text(json.dumps({"type": "ping", "id": 1}))
        wait_for(lambda: ws.receive_json()["type"] == "pong")  # the socket lives


def test_a_failing_background_step_is_an_alert_and_the_ticker_goes_on(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    runtime = client.app.state.runtime  # type: ignore[attr-defined]
    calls = {"n": 0}
    original = runtime.hub.broadcast

    def flaky(frame: Any, key: str | None = None) -> None:
        if key == "status":
            calls["n"] += 1
            if calls["n"] == 1:
                raise RuntimeError("injected failure")
        original(frame, key)

    monkeypatch.setattr(runtime.hub, "broadcast", flaky)
    with client.websocket_connect("/ws"):  # status frames are built for a client only
        wait_for(lambda: runtime.hub.clients)
        runtime.state.update_status(replay=True)  # a status change: the ticker sends a frame
        alerts = wait_for(
            lambda: [
                a for a in client.get("/api/state").json()["alerts"] if a["key"] == "server:status"
            ]
        )
        assert alerts[0]["level"] == "error" and "injected failure" in alerts[0]["message"]
        runtime.state.update_status(replay=False)
        wait_for(lambda: calls["n"] >= 2)  # the ticker lived on: the next change went out

    def broken_tick() -> None:
        raise ValueError("mission tick injected")

    monkeypatch.setattr(runtime.missions.runner, "tick", lambda _now: broken_tick())
    wait_for(
        lambda: any(
            a["key"] == "server:missions" for a in client.get("/api/state").json()["alerts"]
        ),
        5.0,
    )


def test_a_bad_handler_on_the_bus_is_counted_and_alerted(
    client: TestClient, publisher: Any
) -> None:
    publisher.publish_bytes("MBOT_ODOMETRY", b"\x00" * 7)
    publisher.publish_bytes(
        "SLAM_POSE",
        channel_codec("SLAM_POSE").encode(
            __import__("botlab.types", fromlist=["Pose2D"]).Pose2D(float("nan"), 0.0, 0.0, 1.0)
        ),
    )
    state = wait_for(lambda: (s := client.get("/api/state").json())["dropped_total"] >= 2 and s)
    assert state["dropped"]["MBOT_ODOMETRY"] == 1 and state["dropped"]["SLAM_POSE"] == 1
    wait_for(
        lambda: (
            {"lcm:MBOT_ODOMETRY", "lcm:SLAM_POSE"}
            <= {a["key"] for a in client.get("/api/state").json()["alerts"]}
        )
    )


def test_serve_refuses_a_taken_port_before_starting_any_node(tmp_path: Path, lcm_url: str) -> None:
    marker = tmp_path / "node-started"
    node = {"name": "marker", "command": [sys.executable, "-c", f"open({str(marker)!r}, 'w')"]}
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        env = {**os.environ, "BOTLAB_NODES": json.dumps([node])}
        run = subprocess.run(
            [
                sys.executable,
                "-m",
                "botlab.cli",
                "serve",
                "--port",
                str(port),
                "--no-viser",
                "--lcm-url",
                lcm_url,
                "--data-dir",
                str(tmp_path / "data"),
            ],
            env=env,
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert run.returncode == 2, run.stderr
    assert f"port {port}" in run.stderr and "taken" in run.stderr
    assert not marker.exists()


# -- issue 19 ----------------------------------------------------------------------------------


@pytest.mark.parametrize("x", [10000, 3e38, 100])
def test_a_far_set_pose_is_422_saying_the_limit_and_never_reaches_slam(
    client: TestClient, recorder: Recorder, x: float
) -> None:
    """Issue 19.1: `POST /api/pose {"x": 10000, ...}` was 202 and SLAM crashed on every restart."""
    sent = recorder.listen("SLAM_INITIAL_POSE", pose2D_t)
    resets = recorder.listen("MBOT_ODOMETRY_RESET", pose2D_t)
    answer = client.post("/api/pose", json={"x": x, "y": 0, "theta": 0})
    assert answer.status_code == 422, answer.text
    assert f"less than or equal to {POSE_LIMIT_M:g}" in answer.text
    assert client.post("/api/pose", json={"x": 0.5, "y": 0, "theta": 0}).status_code == 202
    recorder.wait("SLAM_INITIAL_POSE")
    assert [p.x for p in sent] == [0.5] and [p.x for p in resets] == [0.5]


LONE = '"\\ud800"'
"""A JSON string holding a lone surrogate: Python reads it, UTF-8 cannot encode it."""


@pytest.mark.parametrize(
    ("method", "path", "text"),
    [
        ("POST", "/api/goal", f'{{"x": 0.2, "y": {LONE}}}'),
        ("POST", "/api/goal", f'{{"x": 0.2, "y": 0.1, {LONE}: 1}}'),
        ("POST", "/api/missions", f'{{"waypoints": [{{"x": 0.5, "y": {LONE}}}]}}'),
        ("POST", "/api/maps", f'{{"name": {LONE}}}'),
        ("POST", "/api/recordings", f'{{"action": "start", "name": {LONE}}}'),
        ("POST", "/api/replay", f'{{"recording": {LONE}, "name": {LONE}}}'),
        ("POST", "/api/slam-runs", f'{{"recording": {LONE}, "params": {{{LONE}: {LONE}}}}}'),
        ("POST", "/api/presets", f'{{"name": {LONE}, "nodes": {LONE}}}'),
        ("POST", "/api/pose", f'{{"x": 0, "y": 0, "theta": {LONE}}}'),
        ("POST", "/api/alerts/ack", f'{{"key": {LONE}}}'),
    ],
)
def test_a_lone_surrogate_is_an_error_that_encodes_never_500(
    client: TestClient, method: str, path: str, text: str
) -> None:
    """Issue 19.5: the 422 handler echoed "\\ud800" and failed to encode it (500)."""
    answer = client.request(
        method, path, content=text.encode(), headers={"content-type": "application/json"}
    )
    assert 400 <= answer.status_code < 500, (path, answer.status_code, answer.text)
    body = answer.json()
    assert body["detail"], body
    answer.content.decode("utf-8")  # strict: the body is UTF-8


def test_every_json_answer_encodes_whatever_it_holds() -> None:
    from server.api.guards import SafeJSONResponse

    body = SafeJSONResponse({"detail": "\ud800", "n": math.nan, "\udfff": [object()]}).body
    back = json.loads(body.decode("utf-8"))
    assert (
        back["detail"] == "\ufffd"
        and back["n"] == "nan"
        and list(back) == ["detail", "n", "\ufffd"]
    )


def tiles_message(
    generation: int, keys: list[tuple[int, int]], *, cleared: bool = False, side: int = 32
) -> MapTiles:
    cells = np.full((len(keys), side, side), -100, dtype=np.int8)
    return MapTiles(
        generation=generation,
        cleared=cleared,
        tile_count=len(keys),
        origin_x_m=0.0,
        origin_y_m=0.0,
        cell_size_m=0.025,
        tile_x=np.array([k[0] for k in keys], dtype=np.int32),
        tile_y=np.array([k[1] for k in keys], dtype=np.int32),
        cells=cells,
        t=1.0,
    )


HOSTILE_TILES = {
    "absurd index": tiles_message(57, [(2**31 - 1, 0)], side=1),
    "generation 0": tiles_message(0, [(0, 0)]),
    "another frame": tiles_message(57, [(0, 0)], side=8),
}
"""Issue 19.3: each of these made exploration fail ("SLAM lost its map")."""


@pytest.mark.parametrize("name", list(HOSTILE_TILES))
def test_a_bad_map_tiles_message_is_dropped_and_the_map_kept(name: str) -> None:
    mosaic = TileMosaic()
    keys = [(x, y) for x in range(6) for y in range(4)]
    mosaic.apply_tiles(tiles_message(56, keys, cleared=True))
    mosaic.apply_tiles(tiles_message(57, keys))
    known = int(np.count_nonzero(mosaic.cells))
    with pytest.raises(ValueError):
        mosaic.apply_tiles(HOSTILE_TILES[name])
    assert int(np.count_nonzero(mosaic.cells)) == known == 24 * 32 * 32
    mosaic.apply_tiles(tiles_message(57, keys[:1]))  # SLAM goes on: its next message is taken
    assert int(np.count_nonzero(mosaic.cells)) == known


def test_a_restarted_slam_is_believed_when_its_cleared_message_was_lost() -> None:
    mosaic = TileMosaic()
    mosaic.apply_tiles(tiles_message(57, [(0, 0), (1, 0)], cleared=True))
    for _ in range(RESTART_BELIEVED - 1):
        with pytest.raises(ValueError):
            mosaic.apply_tiles(tiles_message(2, [(0, 0)]))
    mosaic.apply_tiles(tiles_message(2, [(0, 0)]))
    assert mosaic.map_generation == 2 and mosaic.tile_count == 1
    mosaic.apply_tiles(tiles_message(1, [(3, 3)], cleared=True))  # a restart says so: at once
    assert mosaic.map_generation == 1 and mosaic.tile_count == 1


def test_bad_map_tiles_on_the_bus_are_counted_and_the_map_shown_stays(
    client: TestClient, publisher: Any
) -> None:
    keys = [(x, y) for x in range(6) for y in range(4)]
    publisher.publish_bytes(
        "SLAM_MAP_TILES", codec.MAP_TILES.encode(tiles_message(3, keys, cleared=True))
    )

    def known() -> int:
        answer = client.get("/api/map.pgm")
        return 0 if answer.status_code != 200 else answer.content.count(b"\xfe")

    shown = wait_for(known)
    for tiles in HOSTILE_TILES.values():
        publisher.publish_bytes("SLAM_MAP_TILES", codec.MAP_TILES.encode(tiles))
    wait_for(lambda: client.get("/api/state").json()["dropped"].get("SLAM_MAP_TILES") == 3)
    assert known() == shown


# -- issue 19.10 -------------------------------------------------------------------------------


def test_a_heading_of_3e38_is_422(client: TestClient) -> None:
    bodies = {
        "/api/goal": {"x": 0.2, "y": 0.2, "theta": 3e38},
        "/api/pose": {"x": 0.2, "y": 0.2, "theta": 3e38},
        "/api/missions": {"waypoints": [{"x": 0.5, "y": 0.5, "theta": 3e38}]},
    }
    for path, body in bodies.items():
        assert client.post(path, json=body).status_code == 422, path
    assert client.post("/api/goal", json={"x": 0.2, "y": 0.2, "theta": 6.0}).status_code != 422


def test_replay_t_s_true_is_not_a_number(client: TestClient) -> None:
    answer = client.post("/api/replay", json={"name": "drive.lcm", "t_s": True})
    assert answer.status_code == 422 and "t_s" in answer.text
    assert client.patch("/api/replay", json={"t_s": True}).status_code == 422


def test_no_auth_off_loopback_is_one_clear_line_not_a_traceback() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "botlab.cli", "serve", "--no-auth", "--host", "0.0.0.0"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2
    assert "Traceback" not in done.stderr and "pydantic" not in done.stderr
    refusal = [line for line in done.stderr.splitlines() if line.startswith("botlab serve:")]
    assert len(refusal) == 1 and "auth" in refusal[0], done.stderr


def test_a_large_chunked_body_is_413(client: TestClient, settings: Settings) -> None:
    chunk = b" " * 1_000_000

    def body() -> Any:
        yield b'{"waypoints": ['
        for _ in range(5):  # 5 MB, no Content-Length: chunked
            yield chunk
        yield b"]}"

    answer = client.post(
        "/api/missions", content=body(), headers={"content-type": "application/json"}
    )
    assert answer.status_code == 413, answer.text
    assert str(settings.max_body_bytes) in answer.text


def test_a_recording_with_too_little_disk_is_507_up_front(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    import shutil

    from server.recording import recordings

    real = shutil.disk_usage

    def nearly_full(path: Any) -> Any:
        usage = real(path)
        return type(usage)(usage.total, usage.total - 10 * 2**20, 10 * 2**20)

    monkeypatch.setattr(recordings.shutil, "disk_usage", nearly_full)
    answer = client.post("/api/recordings", json={"action": "start"})
    assert answer.status_code == 507 and "MiB free" in answer.text, answer.text
    assert client.get("/api/recordings").json()["recorder"] is None  # none started


def test_the_missions_table_keeps_the_last_n(tmp_path: Path) -> None:
    from server.control.mission_store import MissionStore

    store = MissionStore(tmp_path / "missions.sqlite", "run-a", keep=10)
    store.save({"id": "m1", "state": "active", "kind": "goal", "message": ""}, 0.0)
    for i in range(2, 60):
        store.save({"id": f"m{i}", "state": "succeeded", "kind": "goal", "message": ""}, i)
    rows = store._db.execute("SELECT id, state FROM missions ORDER BY seq").fetchall()
    store.close()
    assert rows[0] == ("m1", "active")  # unfinished: kept
    assert [r[0] for r in rows[1:]] == [f"m{i}" for i in range(50, 60)]


def test_recordings_and_node_logs_need_the_token(settings: Settings) -> None:
    from server_helpers import anonymous_client

    from server.app import create_app

    with anonymous_client(create_app(settings)) as anonymous:
        for path in (
            "/api/recordings/drive.lcm/download",
            "/api/recordings/drive.lcm/mcap",
            "/api/nodes/slam/log",
            "/api/nodes/slam",
        ):
            assert anonymous.get(path).status_code == 401, path
        assert anonymous.get("/api/state").status_code == 200  # other reads stay open
