"""Missions survive the server: kept in SQLite in the data directory; after a crash finished
ones are listed as they ended and the interrupted one says so, never "succeeded"; an
exploration whose SLAM lost its map pauses instead of completing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from server_helpers import TEST_TOKEN, authorized_client, free_port, wait_for

from botlab.codes import ExplorationResult, ExplorationState
from botlab.jsonable import to_jsonable
from botlab.messages import ExplorationStatus
from botlab.types import OccupancyGrid
from server.app import create_app
from server.control.mission_control import MAP_LOSS_CONFIRM_S
from server.control.mission_store import MissionStore
from server.core.config import Settings
from server.core.datadir import DataDir
from server.model.alerts import AlertLevel
from server.model.missions import Mission, WaypointResult


def two_missions(client: object) -> tuple[str, str, str]:
    """A cancelled mission, an active one and a pending one (ids)."""
    post = client.post  # type: ignore[attr-defined]
    done = post("/api/missions", json={"waypoints": [{"x": 0.5, "y": 0.0}]}).json()["id"]
    assert client.delete(f"/api/missions/{done}").json()["state"] == "cancelled"  # type: ignore[attr-defined]
    active = post("/api/missions", json={"waypoints": [{"x": 1.0, "y": 0.0}]}).json()["id"]
    pending = post("/api/missions", json={"kind": "explore"}).json()["id"]
    return done, active, pending


def test_missions_outlive_the_server_and_the_unfinished_are_interrupted(settings: Settings) -> None:
    with authorized_client(create_app(settings)) as client:
        done, active, pending = two_missions(client)
        states = {m["id"]: m["state"] for m in client.get("/api/missions").json()}
        assert states == {done: "cancelled", active: "active", pending: "pending"}
    # a second server on the same data directory (the first one stopped without finishing)
    with authorized_client(create_app(settings)) as client:
        listed = {m["id"]: m for m in client.get("/api/missions").json()}
        assert listed[done]["state"] == "cancelled"
        for mission_id in (active, pending):
            assert listed[mission_id]["state"] == "interrupted"
            assert "stopped while this mission was" in listed[mission_id]["message"]
            assert listed[mission_id]["finished_s"] is not None
        assert client.get(f"/api/missions/{active}").json()["state"] == "interrupted"
        new = client.post("/api/missions", json={"waypoints": [{"x": 0.2, "y": 0.0}]}).json()
        assert new["id"] not in listed  # ids continue across runs
        assert [m["id"] for m in client.get("/api/missions").json()][-1] == new["id"]


def test_missions_and_goals_go_on_numbering_across_server_runs(settings: Settings) -> None:
    """Each series continues after its own largest number, and the list keeps their order."""
    with authorized_client(create_app(settings)) as client:
        post = client.post
        first = post("/api/missions", json={"waypoints": [{"x": 0.5, "y": 0.0}]}).json()["id"]
        assert post("/api/goal", json={"x": 1.0, "y": 0.0}).status_code == 202
        second = post("/api/missions", json={"kind": "explore"}).json()["id"]
        assert (first, second) == ("m1", "m2")
    with authorized_client(create_app(settings)) as client:
        post = client.post
        assert post("/api/goal", json={"x": 1.0, "y": 0.5}).status_code == 202
        third = post("/api/missions", json={"waypoints": [{"x": 0.2, "y": 0.0}]}).json()["id"]
        assert third == "m3"
        ids = [m["id"] for m in client.get("/api/missions").json()]
        assert ids == ["m1", "g1", "m2", "g2", "m3"]


def killed_run_missions(data_dir: Path) -> None:
    """What kill -9 of a server leaves in its database: a waypoints mission active at its second
    waypoint (the first reached), an exploration waiting behind it (issue 19.4)."""
    store = MissionStore(DataDir(data_dir).missions_db, "killed-run/0000")
    reached = WaypointResult(0, 0.5, 0.0, None, reached=True, started_s=10.0, finished_s=20.0)
    drive = Mission("m1", "waypoints", "active", 10.0, [reached], started_s=10.0, current=1)
    drive.waypoints += [
        WaypointResult(1, 1.0, 0.5, 1.5, started_s=20.0),
        WaypointResult(2, 0.2, 0.0, None),
    ]
    explore = Mission("m2", "explore", "pending", 11.0, [], return_home=True)
    for mission in (drive, explore):
        store.save(to_jsonable(mission), 30.0)
    store.close()


def test_an_interrupted_mission_is_resumed_as_a_new_one_or_cancelled(settings: Settings) -> None:
    """Issue 19.4: after a kill -9 the missions are `interrupted`; resuming one queues a new
    mission with the waypoints not reached yet, once; cancelling one makes it `cancelled`; both
    are kept in the database for the next server."""
    killed_run_missions(settings.data_dir)
    with authorized_client(create_app(settings)) as client:
        assert client.get("/api/missions/m1").json()["state"] == "interrupted"
        resumed = client.post("/api/missions/m1/resume")
        assert resumed.status_code == 201, resumed.text
        new = resumed.json()
        assert new["id"] == "m3" and new["kind"] == "waypoints" and new["state"] == "active"
        assert new["resumed_from"] == "m1"
        assert [(w["x"], w["y"], w["theta"]) for w in new["waypoints"]] == [
            (1.0, 0.5, 1.5),
            (0.2, 0.0, None),
        ]
        old = client.get("/api/missions/m1").json()
        assert old["state"] == "interrupted" and old["resumed_as"] == "m3"
        again = client.post("/api/missions/m1/resume")
        assert again.status_code == 409 and "resumed as m3" in again.json()["detail"]

        cancelled = client.delete("/api/missions/m2")
        assert cancelled.status_code == 200
        assert cancelled.json()["state"] == "cancelled"
        assert client.get("/api/missions/m2").json()["state"] == "cancelled"
        assert client.post("/api/missions/m2/resume").status_code == 409
        assert client.post("/api/missions/m9/resume").status_code == 404
        assert client.post("/api/missions/m3/resume").status_code == 404  # this run's
    with authorized_client(create_app(settings)) as client:  # the next server sees the same
        listed = {m["id"]: m for m in client.get("/api/missions").json()}
        assert listed["m1"]["resumed_as"] == "m3" and listed["m1"]["state"] == "interrupted"
        assert listed["m2"]["state"] == "cancelled"
        assert listed["m3"]["state"] == "interrupted" and listed["m3"]["resumed_from"] == "m1"
        explore = client.post("/api/missions/m3/resume").json()
        assert explore["waypoints"][0]["x"] == 1.0  # it had reached none of its own


def test_a_resumed_exploration_keeps_return_home(settings: Settings) -> None:
    killed_run_missions(settings.data_dir)
    with authorized_client(create_app(settings)) as client:
        new = client.post("/api/missions/m2/resume").json()
        assert new["kind"] == "explore" and new["return_home"] is True
        assert new["resumed_from"] == "m2" and new["state"] == "active"


def test_cancelling_an_interrupted_mission_on_a_broken_store_is_an_alert(
    settings: Settings,
) -> None:
    killed_run_missions(settings.data_dir)
    with authorized_client(create_app(settings)) as client:
        runtime = client.app.state.runtime  # type: ignore[attr-defined]
        runtime.missions.store.close()  # the database is gone (a full disk, a lost mount)
        cancelled = client.delete("/api/missions/m2")
        assert cancelled.status_code == 200 and cancelled.json()["state"] == "cancelled"
        (alert,) = [a for a in runtime.state.alerts() if a.key == "server:mission-store"]
        assert alert.level == AlertLevel.ERROR and "not being saved" in alert.message


def test_a_damaged_row_is_never_succeeded(tmp_path: Path) -> None:
    store = MissionStore(tmp_path / "missions.sqlite", "run-a")
    store.save({"id": "m7", "state": "active", "kind": "explore", "message": ""}, 1.0)
    store.close()
    later = MissionStore(tmp_path / "missions.sqlite", "run-b")
    assert later.interrupt_unfinished(5.0) == ["m7"]
    (row,) = later.earlier(10)
    assert row["state"] == "interrupted" and row["finished_s"] == 5.0
    assert later.last_number("m") == 7 and later.last_number("g") == 0
    assert later.interrupt_unfinished(6.0) == []  # done once


def test_an_exploration_pauses_with_an_error_when_slam_loses_its_map(client: object) -> None:
    """Issue 19.3: a real loss (lasting MAP_LOSS_CONFIRM_S) pauses the exploration, with an
    error alert, rather than failing it; it never "succeeds" on the lost map."""
    runtime = client.app.state.runtime  # type: ignore[attr-defined]
    missions = runtime.missions
    now = [1000.0]
    missions.clock = lambda: now[0]
    mission = missions.create("explore", [])
    missions.on_exploration(
        ExplorationStatus(ExplorationState.EXPLORING_MAP, ExplorationResult.IN_PROGRESS)
    )
    cells = np.zeros((100, 100), np.int8)
    cells[:60] = -100
    missions.on_map(OccupancyGrid(cells, 0.0, 0.0, 0.05))
    restarted = np.zeros((100, 100), np.int8)
    restarted[:5] = -100  # a SLAM that started over: 5 rows known instead of 60
    missions.on_map(OccupancyGrid(restarted, 0.0, 0.0, 0.05))
    assert not missions.runner.get(mission.id).paused  # not yet: it may be a resume
    now[0] += MAP_LOSS_CONFIRM_S
    missions.on_map(OccupancyGrid(restarted, 0.0, 0.0, 0.05))
    paused = missions.runner.get(mission.id)
    assert paused.state == "active" and paused.paused
    alerts = [a for a in runtime.state.alerts() if a.key == f"mission:{mission.id}:map"]
    assert alerts and alerts[0].level == AlertLevel.ERROR
    assert "SLAM lost its map" in alerts[0].message
    missions.on_exploration(
        ExplorationStatus(ExplorationState.COMPLETED_EXPLORATION, ExplorationResult.COMPLETE)
    )
    assert missions.runner.get(mission.id).state != "succeeded"


def test_a_slam_restart_that_resumes_its_checkpoint_is_not_a_lost_map(client: object) -> None:
    runtime = client.app.state.runtime  # type: ignore[attr-defined]
    missions = runtime.missions
    now = [1000.0]
    missions.clock = lambda: now[0]
    mission = missions.create("explore", [])
    missions.on_exploration(
        ExplorationStatus(ExplorationState.EXPLORING_MAP, ExplorationResult.IN_PROGRESS)
    )
    cells = np.zeros((100, 100), np.int8)
    cells[:60] = -100
    missions.on_map(OccupancyGrid(cells, 0.0, 0.0, 0.05))
    first = np.zeros((100, 100), np.int8)
    first[:5] = -100  # the resumed map's first tiles message
    missions.on_map(OccupancyGrid(first, 0.0, 0.0, 0.05))
    now[0] += 1.0
    missions.on_map(OccupancyGrid(cells, 0.0, 0.0, 0.05))  # whole again
    now[0] += MAP_LOSS_CONFIRM_S
    missions.on_map(OccupancyGrid(cells, 0.0, 0.0, 0.05))
    going = missions.runner.get(mission.id)
    assert going.state == "active" and not going.paused


@pytest.mark.slow
@pytest.mark.parametrize("resume", [False, True], ids=["new run", "--resume"])
def test_kill_9_of_the_server_keeps_its_missions(
    tmp_path: Path, lcm_url: str, resume: bool
) -> None:
    """Issue 19.4: with `--resume` (the same run folder) `/api/missions` listed none of them
    and `GET /api/missions/ID` was 404."""
    port = free_port()
    data = tmp_path / "data"
    serve = [
        sys.executable,
        "-m",
        "botlab.cli",
        "serve",
        "--port",
        str(port),
        "--no-viser",
        "--no-nodes",
        "--lcm-url",
        lcm_url,
        "--data-dir",
        str(data),
    ]
    env = {**os.environ, "BOTLAB_TOKEN": TEST_TOKEN}
    base = f"http://127.0.0.1:{port}"

    def start(*extra: str) -> subprocess.Popen[bytes]:
        proc = subprocess.Popen(
            [*serve, *extra],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        wait_for(lambda: _call(base, "GET", "/api/state") is not None, 40.0)
        return proc

    first = start()
    try:
        active = _call(base, "POST", "/api/missions", {"waypoints": [{"x": 1.0, "y": 0.0}]})
        assert active is not None and active["state"] == "active"
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.wait(10)
    if resume:  # a run with a SLAM checkpoint to resume
        (data / "runs").mkdir(parents=True, exist_ok=True)
        runs = sorted((data / "runs").iterdir())
        assert runs
        (runs[-1] / "slam.ckpt.npz").write_bytes(b"")
    second = start(*(["--resume"] if resume else []))
    try:
        listed = {m["id"]: m for m in _call(base, "GET", "/api/missions") or []}
        assert listed[active["id"]]["state"] == "interrupted"
        one = _call(base, "GET", f"/api/missions/{active['id']}")
        assert isinstance(one, dict) and one["state"] == "interrupted"
    finally:
        os.killpg(second.pid, signal.SIGTERM)
        second.wait(20)


def _call(base: str, method: str, path: str, body: object = None) -> object:
    import urllib.error
    import urllib.request

    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method=method)
    req.add_header("Authorization", f"Bearer {TEST_TOKEN}")
    if data is not None:
        req.add_header("Content-Type", "application/json")
    try:
        with urllib.request.urlopen(req, timeout=5) as resp:
            return json.loads(resp.read() or b"null")
    except (urllib.error.URLError, ConnectionError):
        return None
