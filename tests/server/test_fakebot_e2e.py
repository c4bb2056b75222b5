"""End to end with the fake bot: the server supervises `botlab sim` and drives it over LCM."""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient
from server_helpers import TEST_TOKEN, authorized_client, wait_for

from bot.cli import sim_command
from server.app import create_app
from server.core.config import NodeSpec, Settings


@pytest.fixture
def bot_client(lcm_url: str) -> Iterator[TestClient]:
    settings = Settings(
        lcm_url=lcm_url,
        token=TEST_TOKEN,
        viser_enabled=False,
        nodes=[NodeSpec(name="bot", command=sim_command(world="square", seed=1, lcm_url=lcm_url))],
    )
    with authorized_client(create_app(settings)) as client:
        yield client


@pytest.mark.slow
def test_the_server_sees_and_drives_the_fake_bot(bot_client: TestClient) -> None:
    client = bot_client
    state = wait_for(
        lambda: (
            (s := client.get("/api/state").json())["poses"].get("odometry")
            and "truth" in s["poses"]
            and s["rates"].get("LIDAR", 0) > 4
            and s
        ),
        timeout_s=60.0,
    )
    assert state["nodes"][0]["state"] == "running" and state["dropped_total"] == 0
    assert wait_for(lambda: client.get("/api/pid").json()["reported"], timeout_s=30.0)
    start = client.get("/api/state").json()["poses"]["odometry"]

    motion_id = client.post("/api/motion", json={"forward_m": 0.3, "speed": 0.2}).json()["id"]
    done = wait_for(
        lambda: (
            (m := client.get("/api/motion").json()["status"])
            and m["id"] == motion_id
            and m["state"] == "done"
            and m
        ),
        timeout_s=60.0,
    )
    assert done["kind"] == "forward"
    end = client.get("/api/state").json()["poses"]["odometry"]
    moved = math.hypot(end["x"] - start["x"], end["y"] - start["y"])
    assert moved == pytest.approx(0.3, abs=0.06)

    with client.websocket_connect("/ws") as ws:
        for _ in range(200):
            frame = ws.receive()
            if frame.get("text") and '"type":"scan"' in frame["text"]:
                break
        else:
            raise AssertionError("no scan frame")
    assert client.post("/api/stop").status_code == 200
