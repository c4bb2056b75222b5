"""The ground station on sim time (`botlab serve --sim-time`, as ROS 2's `use_sim_time`): its
own timeouts (stale poses, mission waypoints) count the seconds of SIM_CLOCK, not the wall's;
nothing is timed before the first stamp; the wall clock by default."""

from __future__ import annotations

import argparse
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from server_helpers import TEST_TOKEN, authorized_client, wait_for

from bot.cli import sim_command
from botlab import channels, codec
from botlab.bus import Bus
from botlab.clock import WALL, SimClock
from botlab.messages import BotTime
from server.api.runtime import Runtime
from server.app import create_app
from server.core.clock import StationClock
from server.core.config import NodeSpec, Settings
from server.station.monitor import Monitor
from server.station.state import GroundState
from server.supervision.supervisor import Supervisor

T0_S = 1_700_000_100.0
"""A sim time (the fake bot's stamps look like Unix dates: `bot.node.SIM_EPOCH_S`), s."""


def test_the_station_clock_is_the_wall_unless_told_sim_time() -> None:
    bus = Bus("memq://")
    try:
        wall = StationClock.on(bus, sim_time=False)
        assert wall.monotonic is WALL and not wall.sim_time and wall.started
        assert wall.dates.now_s() == pytest.approx(time.time(), abs=60.0)  # a date, not uptime
        sim = StationClock.on(bus, sim_time=True)
        assert sim.sim_time and not sim.started
        assert sim.monotonic.now_s() == 0.0, "zero before the first SIM_CLOCK, as in ROS"
        bus.send(channels.SIM_CLOCK, codec.BOT_TIME, BotTime(T0_S))
        bus.handle_pending()
        assert sim.started
        assert sim.monotonic.now_s() == sim.dates.now_s() == T0_S
    finally:
        bus.close()


def test_a_pose_is_stale_after_two_sim_seconds_and_not_before_the_clock_runs() -> None:
    state, clock = GroundState(), SimClock()
    monitor = Monitor(state, {}, clock=clock)
    monitor.on_pose("odometry")  # before the first stamp: its time is not known
    clock.set(T0_S)  # the clock jumps from zero to the sim's time
    monitor.tick()
    assert state.alerts() == [], "a pose seen before the clock ran is not 1.7e9 s old"
    monitor.on_pose("odometry")
    clock.set(T0_S + 1.9)
    monitor.tick()
    assert state.alerts() == []
    clock.set(T0_S + 2.1)
    monitor.tick()
    (alert,) = state.alerts()
    assert alert.active and alert.message.startswith("stale pose: no MBOT_ODOMETRY for 2 s")


def test_serve_sim_time_gives_the_worker_nodes_sim_time_and_the_sim_its_clock() -> None:
    from server.cli_demo import configure as configure_demo
    from server.cli_demo import demo_settings
    from server.cli_serve import configure, settings_from_args

    parser = argparse.ArgumentParser()
    configure(parser)
    assert not settings_from_args(parser.parse_args([])).sim_time
    settings = settings_from_args(parser.parse_args(["--sim-time", "--lcm-url", "memq://"]))
    assert settings.sim_time
    supervisor = Supervisor(settings.supervised_nodes(), settings.lcm_url, sim_time=True)
    joined = supervisor.get("planner+guidance+explorer").argv
    parts = " ".join(joined).split(" + ")
    assert len(parts) == 3 and all(p.endswith("--lcm-url memq:// --sim-time") for p in parts)
    assert supervisor.get("slam").argv[-1] == "--sim-time"
    custom = NodeSpec(name="mine", command=["my-node", "--rate", "2"])
    assert custom.argv("memq://", sim_time=True) == ["my-node", "--rate", "2"]  # as given
    wall = Supervisor(settings.supervised_nodes(), settings.lcm_url)
    assert all("--sim-time" not in n.argv for n in wall.nodes.values())

    demo = argparse.ArgumentParser()
    configure_demo(demo)
    bot = demo_settings(demo.parse_args(["--sim-time"])).nodes[0]
    assert bot.name == "bot" and "--publish-clock" in bot.command
    assert "--publish-clock" not in demo_settings(demo.parse_args([])).nodes[0].command


@pytest.fixture
def sim_station(lcm_url: str, tmp_path: Path) -> Iterator[tuple[TestClient, Bus]]:
    settings = Settings(
        lcm_url=lcm_url,
        nodes=[],
        viser_enabled=False,
        token=TEST_TOKEN,
        data_dir=tmp_path / "data",
        sim_time=True,
        mission_waypoint_timeout_s=5.0,
    )
    publisher = Bus(lcm_url)
    with authorized_client(create_app(settings)) as client:
        yield client, publisher
    publisher.close()


def _runtime(client: TestClient) -> Runtime:
    runtime: Runtime = client.app.state.runtime  # type: ignore[attr-defined]
    return runtime


def _clock_at(client: TestClient, publisher: Bus, t_s: float) -> None:
    """SIM_CLOCK at `t_s`, once the station has it; then the missions' tick."""
    publisher.send(channels.SIM_CLOCK, codec.BOT_TIME, BotTime(t_s))
    runtime = _runtime(client)
    wait_for(lambda: runtime.clock.monotonic.now_s() == t_s)
    runtime.missions.tick()


def test_a_waypoint_times_out_after_its_sim_seconds(sim_station: tuple[TestClient, Bus]) -> None:
    client, publisher = sim_station
    early = client.post("/api/goal", json={"x": 1.0, "y": 0.0})
    assert early.status_code == 409 and "no sim clock yet" in early.json()["detail"]
    _clock_at(client, publisher, T0_S)
    created = client.post("/api/missions", json={"waypoints": [{"x": 1.0, "y": 0.0}]})
    assert created.status_code == 201, created.text
    mission_id = created.json()["id"]

    def mission() -> dict[str, Any]:
        body: dict[str, Any] = client.get(f"/api/missions/{mission_id}").json()
        return body

    assert mission()["started_s"] == T0_S  # mission times are sim times
    _clock_at(client, publisher, T0_S + 4.9)  # nobody plans: only the clock moves
    assert mission()["state"] == "active"
    _clock_at(client, publisher, T0_S + 5.1)
    failed = mission()
    assert failed["state"] == "failed" and "not reached in 5 s" in failed["message"]
    assert failed["finished_s"] == T0_S + 5.1


# -- end to end: the fake bot as a supervised process, stopped (SIGSTOP) for a while -----------

STOP_TIMEOUT_S = 3.0
"""The missions' waypoint timeout in the end-to-end test, s."""
STOPPED_WALL_S = 5.0
"""How long the sim is stopped: past the timeout and the stale-pose limit (2 s), and a tick of
each (1 s), in wall seconds, s."""


@pytest.fixture(params=["sim", "wall"])
def station_on_a_sim(
    request: pytest.FixtureRequest, lcm_url: str, tmp_path: Path
) -> Iterator[tuple[TestClient, str]]:
    """The ground station supervising the fake bot at 4× (no LIDAR), on sim time or on the
    wall clock; the bot publishes SIM_CLOCK either way."""
    clock: str = request.param
    extra = ["--publish-clock", "--no-lidar"]
    bot = sim_command(world="square", speed=4.0, seed=1, lcm_url=lcm_url, extra_args=extra)
    settings = Settings(
        lcm_url=lcm_url,
        nodes=[NodeSpec(name="bot", command=bot)],
        viser_enabled=False,
        token=TEST_TOKEN,
        data_dir=tmp_path / "data",
        sim_time=clock == "sim",
        mission_waypoint_timeout_s=STOP_TIMEOUT_S,
    )
    with authorized_client(create_app(settings)) as client:
        yield client, clock


@pytest.mark.slow
def test_a_stopped_sim_stops_the_clock_of_a_station_on_sim_time(
    station_on_a_sim: tuple[TestClient, str],
) -> None:
    """Sim stopped: on sim time no time passes (as under Gazebo's pause), so the bot that
    published a moment ago in sim time is not stale and the waypoint does not time out, until
    the sim runs again and its seconds pass; on the wall clock both happen while it is stopped
    (the real-time path, and the proof that the first half can fail)."""
    client, clock = station_on_a_sim
    wait_for(lambda: client.get("/api/state").json()["poses"].get("odometry"), 60.0)
    wait_for(lambda: _runtime(client).clock.started)
    (bot,) = [n for n in client.get("/api/nodes").json() if n["name"] == "bot"]
    assert bot["state"] == "running" and bot["pid"]

    def stale() -> bool:
        return any(a["key"] == "pose:odometry" and a["active"] for a in _alerts(client))

    def mission(mission_id: str) -> dict[str, Any]:
        body: dict[str, Any] = client.get(f"/api/missions/{mission_id}").json()
        return body

    os.kill(bot["pid"], signal.SIGSTOP)
    try:
        created = client.post("/api/missions", json={"waypoints": [{"x": 0.5, "y": 0.0}]})
        assert created.status_code == 201, created.text
        mission_id = created.json()["id"]
        if clock == "wall":
            failed = wait_for(lambda: mission(mission_id)["state"] == "failed", 20.0)
            assert failed and wait_for(stale, 20.0)
            return
        time.sleep(STOPPED_WALL_S)  # a window for what must not happen
        assert mission(mission_id)["state"] == "active"
        assert not stale()
    finally:
        os.kill(bot["pid"], signal.SIGCONT)
    done = wait_for(lambda: (m := mission(mission_id))["state"] != "active" and m, 20.0)
    assert done["state"] == "failed" and f"not reached in {STOP_TIMEOUT_S:g} s" in done["message"]
    assert done["finished_s"] - done["started_s"] >= STOP_TIMEOUT_S  # sim seconds passed
    assert not any(a["key"] == "pose:odometry" for a in _alerts(client)), "never stale"


def _alerts(client: TestClient) -> list[dict[str, Any]]:
    body: list[dict[str, Any]] = client.get("/api/alerts").json()
    return body
