"""The /ws websocket: hello and state for late joiners, map frames, messages, slow clients."""

from __future__ import annotations

import asyncio
import base64
import json
import math
import os
import socket
import time
import urllib.request
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import websockets
from fastapi.testclient import TestClient
from server_helpers import Recorder, uvicorn_in_thread, wait_for

from botlab import codec
from botlab.bus import Bus
from botlab.codec import grid_to_lcm, pose_to_lcm, scan_to_lcm
from botlab.messages import MapTiles, Path2D
from botlab.types import LidarScan, OccupancyGrid, Pose2D
from lcmtypes import planner_request_t, twist2D_t
from server.core.config import Settings
from server.wire.protocol import PROTOCOL_VERSION, parse_map_frame


def grid(cells: np.ndarray, t: float) -> OccupancyGrid:
    return OccupancyGrid(cells, -2.0, -1.0, 0.05, t)


def scan(t: float, n: int = 360) -> LidarScan:
    thetas = np.linspace(0.01, 2 * np.pi, n)
    return LidarScan(t, np.full(n, 1.5), thetas, np.zeros(n), np.zeros(n))


def receive_until(ws: Any, predicate: Any, limit: int = 200) -> list[Any]:
    """Frames (text parsed, binary as (header, cells)) up to the first that satisfies predicate."""
    seen = []
    for _ in range(limit):
        message = ws.receive()
        if message.get("text") is not None:
            frame: Any = json.loads(message["text"])
        else:
            frame = parse_map_frame(message["bytes"])
        seen.append(frame)
        if predicate(frame):
            return seen
    raise AssertionError(f"not received in {limit} frames: {seen[-5:]}")


def is_map(frame: Any, full: bool | None = None) -> bool:
    return (
        isinstance(frame, tuple)
        and frame[0]["layer"] == "map"
        and (full is None or frame[0]["full"] is full)
    )


def test_late_joiner_gets_hello_then_the_whole_state(client: TestClient, publisher: Bus) -> None:
    cells = np.zeros((40, 50), dtype=np.int8)
    cells[5:8, 10:30] = 110
    publisher.publish("SLAM_MAP", grid_to_lcm(grid(cells, 1.0)))
    for i in range(3):
        publisher.publish("MBOT_ODOMETRY", pose_to_lcm(Pose2D(0.1 * i, 0, 0, float(i))))
    publisher.publish("LIDAR", scan_to_lcm(scan(2.0)))
    publisher.publish(
        "CONTROLLER_PATH", codec.PATH.to_lcm(Path2D((Pose2D(0, 0), Pose2D(1, 1, 0.5)), 2.0))
    )
    seen: dict[str, Any] = {}

    def arrived() -> bool:
        state = client.get("/api/state").json()
        seen.update(state=state, points=client.get("/api/trajectory?source=odometry").json())
        return bool(state["map"] and state["path_length"] == 2 and state["scan"])

    try:
        wait_for(lambda: arrived() and len(seen["points"]["points"]) >= 3)
    except AssertionError:
        raise AssertionError(f"not all arrived: {seen}") from None
    assert len(seen["points"]["points"]) == 3, seen
    time.sleep(0.2)  # one more pose tick

    with client.websocket_connect("/ws") as ws:
        first = json.loads(ws.receive_text())
        assert first["type"] == "hello" and first["version"] == PROTOCOL_VERSION == 6
        assert "LIDAR" in first["channels"]
        frames = receive_until(ws, lambda f: is_map(f, full=True))
        types = [f["type"] if isinstance(f, dict) else f[0]["layer"] for f in frames]
        assert {"trajectory", "pose", "scan", "path", "nodes", "status"} <= set(types)
        trajectory = next(f for f in frames if isinstance(f, dict) and f["type"] == "trajectory")
        assert trajectory["source"] == "odometry" and len(trajectory["points"]) == 3
        path = next(f for f in frames if isinstance(f, dict) and f["type"] == "path")
        second = path["path"]["poses"][1]
        assert (second["x"], second["y"], second["theta"]) == pytest.approx((1.0, 1.0, 0.5))
        header, data = frames[-1]
        assert (header["width"], header["height"]) == (50, 40)
        assert header["tiles"] == [{"x0": 0, "y0": 0, "w": 50, "h": 40}]
        assert header["tag"] == 1 and header["origin_x_m"] == -2.0 and header["encoding"] == "zlib"
        generation = header["generation"]
        np.testing.assert_array_equal(np.frombuffer(data, np.int8).reshape(40, 50), cells)

        # afterwards only the changed rectangle travels
        cells2 = cells.copy()
        cells2[20, 40] = -90
        cells2[22, 41] = 50
        publisher.publish("SLAM_MAP", grid_to_lcm(grid(cells2, 2.0)))
        header, data = receive_until(ws, lambda f: is_map(f, full=False))[-1]
        assert header["tiles"] == [{"x0": 40, "y0": 20, "w": 2, "h": 3}]
        assert header["generation"] == generation
        np.testing.assert_array_equal(
            np.frombuffer(data, np.int8).reshape(3, 2), cells2[20:23, 40:42]
        )
        # a new size sends a full frame again
        publisher.publish("SLAM_MAP", grid_to_lcm(grid(np.zeros((10, 10), np.int8), 3.0)))
        header, _ = receive_until(ws, lambda f: is_map(f))[-1]
        assert header["full"] and header["width"] == 10 and header["generation"] == generation + 1


def test_client_messages_and_bad_json(client: TestClient, recorder: Recorder) -> None:
    recorder.listen("PATH_REQUEST", planner_request_t)
    recorder.listen("MBOT_VEL_CMD", twist2D_t)
    with client.websocket_connect("/ws") as ws:
        ws.send_text("{not json")
        error = receive_until(ws, lambda f: isinstance(f, dict) and f["type"] == "error")[-1]
        assert "bad JSON" in error["message"]
        ws.send_text(json.dumps({"type": "teleport"}))
        error = receive_until(ws, lambda f: isinstance(f, dict) and f["type"] == "error")[-1]
        assert "unknown message type" in error["message"]
        ws.send_text(json.dumps({"type": "velocity", "vx": "fast"}))
        error = receive_until(ws, lambda f: isinstance(f, dict) and f["type"] == "error")[-1]
        assert "vx" in error["message"]
        ws.send_bytes(b"\x00binary")
        receive_until(ws, lambda f: isinstance(f, dict) and f["type"] == "error")
        ws.send_text(json.dumps({"type": "ping", "id": 7}))
        pong = receive_until(ws, lambda f: isinstance(f, dict) and f["type"] == "pong")[-1]
        assert pong["id"] == 7
        # the connection still works: a goal and a teleop command reach LCM
        ws.send_text(json.dumps({"type": "goal", "x": 0.5, "y": -0.5, "theta": 1.0}))
        goal = receive_until(ws, lambda f: isinstance(f, dict) and f["type"] == "goal")[-1]
        assert {k: goal["goal"][k] for k in ("x", "y", "theta")} == {
            "x": 0.5,
            "y": -0.5,
            "theta": 1.0,
        }
        assert goal["goal"]["t"] > 0
        (request,) = recorder.wait("PATH_REQUEST")
        assert (request.goal.x, request.goal.theta) == pytest.approx((0.5, 1.0))
        ws.send_text(json.dumps({"type": "velocity", "vx": 0.2, "wz": 0.1}))
        (vel,) = recorder.wait("MBOT_VEL_CMD")
        assert (vel.vx, vel.wz) == pytest.approx((0.2, 0.1))
        # a pose estimate resets the trajectories, and every client hears it
        ws.send_text(json.dumps({"type": "set_pose", "x": 1.0, "y": 2.0, "theta": 0.0}))
        reset = receive_until(ws, lambda f: isinstance(f, dict) and f["type"] == "trajectory")
        assert reset[-1]["points"] == []
        # ... and pauses guidance until `resume`
        paused = receive_until(ws, lambda f: isinstance(f, dict) and f.get("paused"))[-1]
        assert paused["type"] == "status" and paused["mission"] is None
        ws.send_text(json.dumps({"type": "resume"}))
        receive_until(
            ws, lambda f: isinstance(f, dict) and f.get("type") == "status" and not f["paused"]
        )
        # an alert is acknowledged by its key; an unknown key is an error frame
        ws.send_text(json.dumps({"type": "ack_alert", "key": "nope"}))
        error = receive_until(ws, lambda f: isinstance(f, dict) and f["type"] == "error")[-1]
        assert "no alert" in error["message"]
        ws.send_text(json.dumps({"type": "ack_alert"}))
        ws.send_text(json.dumps({"type": "ping", "id": 8}))
        receive_until(ws, lambda f: isinstance(f, dict) and f["type"] == "pong")


@pytest.fixture
def live_server(settings: Settings) -> Iterator[str]:
    """A real uvicorn on 127.0.0.1 and a free port; yields its ws URL."""
    with uvicorn_in_thread(settings, ws_ping_interval=None) as port:
        yield f"ws://127.0.0.1:{port}/ws"


def never_reading_client(port: int) -> socket.socket:
    """A websocket client that completes the handshake and then never reads again."""
    raw = socket.socket()
    raw.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connect: a small window
    raw.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    raw.sendall(
        (
            f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    answer = raw.recv(1024)  # the 101 (and maybe the start of hello); nothing more, ever
    assert answer.startswith(b"HTTP/1.1 101"), answer
    return raw


async def _slow_and_fast(url: str, publisher: Bus, n_scans: int) -> dict[str, Any]:
    port = int(url.rsplit(":", 1)[1].split("/")[0])
    raw = never_reading_client(port)
    fast = await websockets.connect(url, max_size=None, ping_interval=None)
    last_t = float(n_scans)
    received: list[float] = []

    async def read_fast() -> None:
        while True:
            message = await fast.recv()
            if isinstance(message, str) and message.startswith('{"type":"scan"'):
                received.append(json.loads(message)["t"])
                if received[-1] == last_t:
                    return

    reader = asyncio.create_task(read_fast())
    for i in range(1, n_scans + 1):
        publisher.publish("LIDAR", scan_to_lcm(scan(float(i), n=3000)))
        await asyncio.sleep(0.002)
    await asyncio.wait_for(reader, 60.0)
    during = await asyncio.to_thread(server_state, port)
    await fast.close()
    raw.close()  # vanishes without a closing handshake
    return {"received": received, "during": during, "port": port}


def server_state(port: int) -> dict[str, Any]:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/state", timeout=5) as response:
        body: dict[str, Any] = json.loads(response.read())
        return body


@pytest.mark.slow
def test_a_client_that_never_reads_does_not_stall_the_others(
    live_server: str, publisher: Bus
) -> None:
    n_scans = 400
    result = asyncio.run(_slow_and_fast(live_server, publisher, n_scans))
    received = result["received"]
    assert received[-1] == n_scans  # the reading client saw the very last scan
    assert len(received) > n_scans // 4  # and kept receiving along the way
    assert received == sorted(received)
    during = result["during"]
    assert during["ws"]["clients"] == 2
    # the client that never reads is stuck with a few pending frames, its stale scans replaced
    # by newer ones and counted, while the other one got (nearly) everything
    slow = max(during["ws"]["per_client"], key=lambda c: c["dropped"])
    assert slow["dropped"] > n_scans // 4 and slow["pending"] >= 1
    assert during["rates"]["LIDAR"] > 0 and during["dropped_total"] == 0
    # the vanished clients are cleaned up and the server still answers
    wait_for(lambda: server_state(result["port"])["ws"]["clients"] == 0, 30.0)


def test_cspace_overlay_grows_the_walls(client: TestClient, publisher: Bus) -> None:
    cells = np.full((60, 60), -100, dtype=np.int8)
    cells[30, 30] = 127  # one wall cell in the middle, 5 cm cells
    publisher.publish("SLAM_MAP", grid_to_lcm(grid(cells, 1.0)))
    wait_for(lambda: client.get("/api/map").status_code == 200)
    with client.websocket_connect("/ws") as ws:
        frames = receive_until(
            ws, lambda f: isinstance(f, tuple) and f[0]["layer"] == "cspace", limit=400
        )
    header, data = frames[-1]
    assert header["tag"] == 2 and header["full"] and (header["width"], header["height"]) == (60, 60)
    assert header["tiles"] == [{"x0": 0, "y0": 0, "w": 60, "h": 60}]
    overlay = np.frombuffer(data, np.uint8).reshape(60, 60)
    settings = client.app.state.runtime.intake.cspace_params  # type: ignore[attr-defined]
    radius_cells = settings.radius_m / 0.05
    clearance_cells = settings.clearance_m / 0.05
    rows, cols = np.mgrid[0:60, 0:60]
    dist = np.hypot(rows - 30, cols - 30)
    assert (overlay[dist <= radius_cells - 1e-6] == 1).all()
    assert (overlay[(dist > radius_cells + 1e-6) & (dist < clearance_cells - 1e-6)] == 2).all()
    assert (overlay[dist > clearance_cells + 1e-6] == 0).all()
    assert overlay[0, 0] == 0 and overlay[30, 30] == 1


def test_tiles_from_slam_travel_as_the_tiles_that_changed(
    client: TestClient, publisher: Bus
) -> None:
    side, cell = 32, 0.05

    def tiles(keys: list[tuple[int, int]], value: int) -> MapTiles:
        return MapTiles(
            generation=1,
            cleared=True,
            tile_count=2,
            origin_x_m=0.0,
            origin_y_m=0.0,
            cell_size_m=cell,
            tile_x=np.array([k[0] for k in keys], dtype=np.int32),
            tile_y=np.array([k[1] for k in keys], dtype=np.int32),
            cells=np.full((len(keys), side, side), value, dtype=np.int8),
            t=1.0,
        )

    publisher.publish_bytes("SLAM_MAP_TILES", codec.MAP_TILES.encode(tiles([(0, 0), (6, 0)], -90)))
    wait_for(lambda: client.get("/api/state").json()["map"])
    with client.websocket_connect("/ws") as ws:
        header, data = receive_until(ws, lambda f: is_map(f, full=True))[-1]
        # the mosaic's array: the tiles and a chunk of unknown cells around them
        col0 = round(-header["origin_x_m"] / cell)
        row0 = round(-header["origin_y_m"] / cell)
        full = np.frombuffer(data, np.int8).reshape(header["height"], header["width"])
        assert (full[row0 : row0 + side, col0 : col0 + side] == -90).all()
        # both tiles change: the two of them travel, not the 7-tile rectangle holding them
        publisher.publish_bytes(
            "SLAM_MAP_TILES", codec.MAP_TILES.encode(tiles([(0, 0), (6, 0)], 100))
        )
        header, data = receive_until(ws, lambda f: is_map(f, full=False))[-1]
        assert header["tiles"] == [
            {"x0": col0, "y0": row0, "w": side, "h": side},
            {"x0": col0 + 6 * side, "y0": row0, "w": side, "h": side},
        ]
        assert len(data) == 2 * side * side and set(data) == {100}


def test_a_slam_trajectory_redraws_the_slam_trace_and_bad_ones_are_counted(
    client: TestClient, publisher: Bus
) -> None:
    # SLAM drove 1 m along x; after a loop closure its keyframes say the heading was 0.2 rad
    for i in range(11):
        publisher.publish("SLAM_POSE", pose_to_lcm(Pose2D(0.1 * i, 0.0, 0.0, 10.0 + 0.1 * i)))
    wait_for(lambda: len(client.get("/api/trajectory?source=slam").json()["points"]) == 11)

    def send(*poses: tuple[float, float, float, float]) -> None:
        path = Path2D(tuple(Pose2D(x, y, th, t) for t, x, y, th in poses), 11.0)
        publisher.publish_bytes("SLAM_TRAJECTORY", codec.PATH.encode(path))

    c, s = math.cos(0.2), math.sin(0.2)
    with client.websocket_connect("/ws") as ws:
        joined = receive_until(ws, lambda f: isinstance(f, dict) and f["type"] == "trajectory")
        assert joined[-1]["reason"] == "connect" and len(joined[-1]["points"]) == 11
        send()  # empty
        send((10.0, 0.0, math.nan, 0.0))
        send((10.5, 0.5, 0.0, 0.0), (10.0, 0.0, 0.0, 0.0))  # out of order
        send((2.0, 0.0, 0.0, 0.0), (9.0, 1.0, 0.0, 0.0))  # a run before a reset
        send((50.0, 0.0, 0.0, 0.0), (60.0, 1.0, 0.0, 0.0))  # another run's clock
        send((10.0, 0.0, 0.0, 0.2), (10.5, 0.5 * c, 0.5 * s, 0.2))
        frames = receive_until(ws, lambda f: isinstance(f, dict) and f["type"] == "trajectory")
        corrected = frames[-1]
        assert (corrected["source"], corrected["reason"]) == ("slam", "corrected")
        points = np.array(corrected["points"])
        assert len(points) == 11
        # the keyframes and the poses between and after them, along the corrected heading
        expected = np.array([(10.0 + 0.1 * i, 0.1 * i * c, 0.1 * i * s, 0.2) for i in range(11)])
        np.testing.assert_allclose(points, expected, atol=1e-5)
    state = client.get("/api/state").json()
    assert state["trajectories"]["slam"] == {"points": 11, "corrections": 1}
    assert state["dropped"]["SLAM_TRAJECTORY"] == 5
    assert state["poses"]["slam"]["theta"] == 0.0, "the pose is SLAM's to give, not redrawn"
    served = client.get("/api/trajectory?source=slam").json()["points"]
    np.testing.assert_allclose(served, expected, atol=1e-5)
