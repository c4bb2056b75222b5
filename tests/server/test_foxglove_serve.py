"""`botlab serve --foxglove`: the live Foxglove endpoint in the server's lifespan, on loopback,
read-only (it offers Foxglove no capability: no publishing, no parameters, no services)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient
from websockets.sync.client import connect

from botlab.bus import Bus
from botlab.codec import pose_to_lcm
from botlab.types import Pose2D
from server.app import create_app
from server.cli_serve import configure, settings_from_args
from server.core.config import Settings

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


def test_the_server_serves_the_bus_to_foxglove_read_only(
    lcm_url: str, tmp_path: Path, publisher: Bus
) -> None:
    settings = Settings(
        lcm_url=lcm_url,
        nodes=[],
        viser_enabled=False,
        data_dir=tmp_path,
        foxglove_enabled=True,
        foxglove_port=0,
    )
    with TestClient(create_app(settings)) as client:
        live: Any = client.app.state.runtime.foxglove  # type: ignore[attr-defined]
        assert live.url.startswith("ws://127.0.0.1:")
        with connect(live.url, subprotocols=SUBPROTOCOLS, open_timeout=10) as ws:
            info = json.loads(ws.recv(timeout=5))
            assert info["op"] == "serverInfo" and info["capabilities"] == []
            topics: set[str] = set()
            deadline = time.monotonic() + 10
            while "/MBOT_ODOMETRY" not in topics and time.monotonic() < deadline:
                publisher.publish("MBOT_ODOMETRY", pose_to_lcm(Pose2D(1.0, 2.0, 0.0, 1.0)))
                try:
                    frame = ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                if isinstance(frame, str) and json.loads(frame)["op"] == "advertise":
                    topics |= {c["topic"] for c in json.loads(frame)["channels"]}
            assert "/MBOT_ODOMETRY" in topics
    assert live._server is None  # stopped with the server


def test_serve_options_turn_it_on() -> None:
    import argparse

    parser = argparse.ArgumentParser()
    configure(parser)
    args = parser.parse_args(["--foxglove", "--foxglove-port", "8766", "--recordings-dir", "/r"])
    settings = settings_from_args(args)
    assert settings.foxglove_enabled and settings.foxglove_port == 8766
    assert settings.recordings_folder() == Path("/r")
    assert not settings_from_args(parser.parse_args([])).foxglove_enabled
