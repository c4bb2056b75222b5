"""Recording from the ground station: `/api/recordings` start, stop, list, download (LCM and
MCAP), delete, the folder's cap (a clean stop, an alert, no new start), bad requests."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import lcm
import numpy as np
import pytest
from fastapi.testclient import TestClient
from server_helpers import TEST_TOKEN, authorized_client, wait_for
from test_ws import receive_until

from botlab.bus import Bus
from botlab.codec import grid_to_lcm, pose_to_lcm
from botlab.types import OccupancyGrid, Pose2D
from server.app import create_app
from server.core.config import Settings
from server.recording.recordings import check_name


def publish_until_recorded(client: TestClient, bus: Bus, count: int) -> None:
    """Publish `count` odometry poses and wait until the recorder has written them all."""
    for k in range(count):
        bus.publish("MBOT_ODOMETRY", pose_to_lcm(Pose2D(0.01 * k, 0.0, 0.0, float(k))))

    def written() -> bool:
        recorder = client.get("/api/recordings").json()["recorder"]
        return recorder["messages"].get("MBOT_ODOMETRY", 0) >= count

    wait_for(written, 10.0)


def test_start_list_download_and_delete_a_recording(
    client: TestClient, publisher: Bus, settings: Settings, tmp_path: Path
) -> None:
    assert client.get("/api/recordings").json()["recorder"] is None
    started = client.post("/api/recordings", json={"action": "start", "name": "run-1"})
    assert started.status_code == 200, started.text
    assert started.json()["name"] == "run-1.lcm" and started.json()["recording"]
    assert client.post("/api/recordings", json={"action": "start"}).status_code == 409
    publish_until_recorded(client, publisher, 30)
    publisher.publish_bytes("NOT_A_TYPE", b"\x00garbage")  # every channel, typed or not
    wait_for(lambda: client.get("/api/recordings").json()["recorder"]["messages"].get("NOT_A_TYPE"))

    stopped = client.post("/api/recordings", json={"action": "stop"}).json()
    assert not stopped["recording"] and stopped["stop_reason"] == "stopped"
    assert client.post("/api/recordings", json={"action": "stop"}).status_code == 409

    body = client.get("/api/recordings").json()
    (listed,) = body["recordings"]
    assert listed["name"] == "run-1.lcm" and listed["complete"]
    assert listed["channels"]["MBOT_ODOMETRY"]["messages"] == 30
    assert listed["channels"]["NOT_A_TYPE"]["messages"] == 1
    assert listed["messages"] == 31 and listed["duration_s"] > 0
    assert body["usage"]["folder"] == str(settings.recordings_folder())
    assert body["usage"]["folder_bytes"] >= listed["size_bytes"] > 0
    assert body["usage"]["disk_free_bytes"] > 0

    log_bytes = client.get("/api/recordings/run-1.lcm/download")
    assert log_bytes.status_code == 200
    saved = tmp_path / "downloaded.lcm"
    saved.write_bytes(log_bytes.content)
    events = list(lcm.EventLog(str(saved), "r"))  # LCM's own reader takes it
    assert [e.channel for e in events].count("MBOT_ODOMETRY") == 30

    assert client.delete("/api/recordings/run-1.lcm").status_code == 204
    assert client.get("/api/recordings").json()["recordings"] == []
    assert not (settings.recordings_folder() / "run-1.lcm.json").exists()
    assert client.delete("/api/recordings/run-1.lcm").status_code == 404


def test_the_mcap_download_holds_every_message(
    client: TestClient, publisher: Bus, tmp_path: Path
) -> None:
    from mcap.reader import make_reader

    client.post("/api/recordings", json={"action": "start", "name": "fox.lcm"})
    publish_until_recorded(client, publisher, 12)
    client.post("/api/recordings", json={"action": "stop"})
    response = client.get("/api/recordings/fox.lcm/mcap")
    assert response.status_code == 200
    assert "fox.mcap" in response.headers["content-disposition"]
    path = tmp_path / "fox.mcap"
    path.write_bytes(response.content)
    with path.open("rb") as file:
        reader = make_reader(file)
        topics = [channel.topic for _, channel, _ in reader.iter_messages()]
    assert topics.count("/MBOT_ODOMETRY") == 12 and topics.count("/lcm/MBOT_ODOMETRY") == 12
    assert client.get("/api/recordings/nope.lcm/mcap").status_code == 404


@pytest.mark.parametrize("name", ["../x.lcm", "a/b.lcm", ".hidden.lcm", "x" * 130, "a b"])
def test_bad_names_are_refused(client: TestClient, name: str) -> None:
    start = client.post("/api/recordings", json={"action": "start", "name": name})
    assert start.status_code == 422
    assert client.get(f"/api/recordings/{name}/download").status_code in (404, 422)


def test_names_get_the_log_suffix() -> None:
    assert check_name("run") == "run.lcm"
    assert check_name("run.lcm") == "run.lcm"
    assert check_name("lcmlog-2024-01-01.00") == "lcmlog-2024-01-01.00"


def map_message(k: int) -> Any:
    cells = np.random.default_rng(k).integers(-127, 127, (200, 200), dtype=np.int8)
    return grid_to_lcm(OccupancyGrid(cells, 0.0, 0.0, 0.05, float(k)))


def test_the_folder_cap_stops_recording_cleanly_with_an_alert(
    lcm_url: str, tmp_path: Path, publisher: Bus
) -> None:
    cap = 1_600_000  # 256 kB stay free for the index: the recording may take about 1.34 MB
    settings = Settings(
        lcm_url=lcm_url,
        nodes=[],
        viser_enabled=False,
        data_dir=tmp_path,
        recordings_max_bytes=cap,
        token=TEST_TOKEN,
    )
    with authorized_client(create_app(settings)) as client, client.websocket_connect("/ws") as ws:
        client.post("/api/recordings", json={"action": "start", "name": "big"})
        for k in range(60):  # 40 kB each: 2.4 MB offered
            publisher.publish("SLAM_MAP", map_message(k))

        def stopped() -> Any:
            recorder = client.get("/api/recordings").json()["recorder"]
            return not recorder["recording"] and recorder

        recorder = wait_for(stopped, 15.0)
        assert recorder["stop_reason"] == "size cap"
        folder = settings.recordings_folder()
        log_path = folder / "big.lcm"
        assert recorder["max_bytes"] == cap - 256 * 1024
        assert log_path.stat().st_size <= recorder["max_bytes"]
        events = list(lcm.EventLog(str(log_path), "r"))  # closed cleanly: every event whole
        assert 20 < len(events) < 60
        assert json.loads((folder / "big.lcm.json").read_text())["stop_reason"] == "size cap"

        def alert() -> Any:
            alerts = client.get("/api/state").json()["alerts"]
            return next((a for a in alerts if a["key"] == "recording"), None)

        raised = wait_for(alert, 5.0)
        assert raised["active"] and "cap" in raised["message"] and "big.lcm" in raised["message"]
        frames = receive_until(
            ws,
            lambda f: (
                isinstance(f, dict) and f["type"] == "recording" and f["stop_reason"] == "size cap"
            ),
        )
        assert frames[-1]["cap_bytes"] == cap and frames[-1]["folder_bytes"] > 1_000_000

        full = client.post("/api/recordings", json={"action": "start"})
        assert full.status_code == 507 and "cap" in full.json()["detail"]
        assert client.delete("/api/recordings/big.lcm").status_code == 204
        assert client.post("/api/recordings", json={"action": "start"}).status_code == 200
        client.post("/api/recordings", json={"action": "stop"})
