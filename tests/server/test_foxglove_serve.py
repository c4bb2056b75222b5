"""`botlab serve --foxglove`: the live Foxglove endpoint in the server's lifespan, on loopback,
read-only (it offers Foxglove no capability: no publishing, no parameters, no services)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from botlab.bus import Bus
from botlab.codec import pose_to_lcm
from botlab.types import Pose2D
from server.api.foxglove_gate import FoxgloveAccess, foxglove_verdict
from server.app import create_app
from server.cli_serve import configure, settings_from_args
from server.core.config import Settings
from server.core.security import AccessPolicy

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
        gated: Any = client.app.state.runtime.foxglove  # type: ignore[attr-defined]
        live = gated.live
        assert gated.url.startswith("ws://127.0.0.1:") and gated.url != live.url
        with connect(gated.url, subprotocols=SUBPROTOCOLS, open_timeout=10) as ws:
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


def foxglove_settings(lcm_url: str, tmp_path: Path) -> Settings:
    return Settings(
        lcm_url=lcm_url,
        nodes=[],
        viser_enabled=False,
        data_dir=tmp_path,
        foxglove_enabled=True,
        foxglove_port=0,
        token="fox-token",
    )


def test_the_foxglove_port_refuses_foreign_origins_and_hosts(lcm_url: str, tmp_path: Path) -> None:
    """Issue 19.2: `Origin: http://evil.example` and `Host: evil.example` streamed 52 channels."""
    with TestClient(create_app(foxglove_settings(lcm_url, tmp_path))) as client:
        url = client.app.state.runtime.foxglove.url  # type: ignore[attr-defined]
        port = url.rsplit(":", 1)[1]
        refused = {
            "foreign origin": {"Origin": "http://evil.example"},
            "foreign host": {"Host": "evil.example"},
            "null origin": {"Origin": "null"},
            "wrong token": {"Authorization": "Bearer nope"},
        }
        for name, headers in refused.items():
            with pytest.raises(InvalidStatus) as caught:
                connect(url, subprotocols=SUBPROTOCOLS, additional_headers=headers, open_timeout=5)
            assert caught.value.response.status_code in (401, 403), name
        for origin in ("https://app.foxglove.dev", f"http://localhost:{port}", None):
            headers = {"Origin": origin} if origin else {}
            with connect(
                url, subprotocols=SUBPROTOCOLS, additional_headers=headers, open_timeout=10
            ) as ws:
                assert json.loads(ws.recv(timeout=5))["op"] == "serverInfo", origin
        assert client.app.state.runtime.foxglove.gate.refused == len(refused)  # type: ignore[attr-defined]


def test_a_client_off_loopback_needs_the_token() -> None:
    policy = AccessPolicy.build(token="t0k", bind_host="127.0.0.1", port=8000)
    access = FoxgloveAccess.build(policy, ["https://app.foxglove.dev"])
    here = {"host": "127.0.0.1:8765"}
    assert foxglove_verdict(access, here, "", "127.0.0.1") == (0, "")
    assert foxglove_verdict(access, here, "", "192.168.1.20")[0] == 401
    assert foxglove_verdict(access, here, "token=t0k", "192.168.1.20") == (0, "")
    assert foxglove_verdict(access, here, "token=bad", "127.0.0.1")[0] == 401
