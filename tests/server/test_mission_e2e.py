"""End to end: the server supervises the fake bot, the SLAM node and the planner and guidance
nodes in one process (as the default stack runs them), and a waypoint mission posted over REST
is driven to success through them. On sim time (`botlab serve --sim-time`, the fake bot with
`--publish-clock`): the nodes and the server count the sim's seconds, whatever the machine's
load does to the sim's pace (the nodes' reaction times still follow the load: only a lockstep
removes that)."""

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
def stack(lcm_url: str) -> Iterator[TestClient]:
    settings = Settings(
        lcm_url=lcm_url,
        token=TEST_TOKEN,
        viser_enabled=False,
        nodes=[
            NodeSpec(
                name="bot",
                command=sim_command(
                    world="square", seed=2, lcm_url=lcm_url, extra_args=["--publish-clock"]
                ),
            ),
            NodeSpec(name="slam"),
            NodeSpec(name="planner+guidance"),
        ],
        sim_time=True,
    )
    with authorized_client(create_app(settings)) as client:
        yield client


@pytest.mark.slow
def test_a_waypoint_mission_succeeds_through_the_real_nodes(stack: TestClient) -> None:
    client = stack
    wait_for(lambda: client.get("/api/map").status_code == 200, timeout_s=90.0)
    pose = wait_for(lambda: client.get("/api/state").json()["poses"].get("slam"), 60.0)

    def planner_listens() -> bool:  # subscribed: a request is not sent into the void
        log = client.get("/api/nodes/planner+guidance").json()["log"]
        return any("planner node on" in line for line in log)

    wait_for(planner_listens, 90.0)
    ahead = (pose["x"] + 0.4 * math.cos(pose["theta"]), pose["y"] + 0.4 * math.sin(pose["theta"]))
    body = {"waypoints": [{"x": ahead[0], "y": ahead[1]}, {"x": pose["x"], "y": pose["y"]}]}
    created = client.post("/api/missions", json=body)
    assert created.status_code == 201, created.text
    mission_id = created.json()["id"]

    def finished() -> dict | None:
        m = client.get(f"/api/missions/{mission_id}").json()
        return m if m["state"] in ("succeeded", "failed") else None

    try:
        mission = wait_for(finished, timeout_s=120.0)
    except AssertionError:
        state = client.get("/api/state").json()
        names = ("slam", "planner+guidance")
        logs = {n: client.get(f"/api/nodes/{n}").json()["log"][-5:] for n in names}
        raise AssertionError(
            {k: state[k] for k in ("mission", "planner", "guidance", "poses")} | logs
        ) from None
    assert mission["state"] == "succeeded", (
        mission["message"],
        client.get("/api/state").json()["planner"],
    )
    first, second = mission["waypoints"]
    assert first["reached"] and second["reached"]
    assert first["distance_m"] == pytest.approx(0.4, abs=0.15)
    assert first["time_s"] > 0 and mission["finished_s"] >= mission["started_s"]
    end = client.get("/api/state").json()["poses"]["slam"]
    assert math.hypot(end["x"] - pose["x"], end["y"] - pose["y"]) < 0.15
    nodes = {n["name"]: n["state"] for n in client.get("/api/nodes").json()}
    assert set(nodes.values()) == {"running"}, nodes
    for name in ("slam", "planner+guidance"):  # each node was started on sim time
        argv = client.get(f"/api/nodes/{name}").json()["argv"]
        assert argv.count("--sim-time") == len(name.split("+")), argv
    sim_t = client.get("/api/state").json()["poses"]["odometry"]["t"]
    assert mission["finished_s"] <= sim_t  # the mission's times are the sim's
