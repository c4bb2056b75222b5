"""SLAM re-run on a recording from the server: a new recording with the run's SLAM_POSE and
SLAM_MAP keyframes (so a recording without maps gets some), replayed like any other, compared
with the original (maps, trajectories, relation metric, against truth); bad requests refused."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient
from replay_helpers import write_drive
from server_helpers import wait_for

from botlab.recording.timeline import Timeline
from server.core.config import Settings


def test_a_slam_run_makes_a_recording_with_maps_and_is_compared(
    client: TestClient, settings: Settings
) -> None:
    folder = settings.recordings_folder()
    folder.mkdir(parents=True)
    write_drive(folder / "drive.lcm", 3.0)
    params = {"map_quality": "80", "hole_width_mm": "300"}
    started = client.post("/api/slam-runs", json={"recording": "drive.lcm", "params": params})
    assert started.status_code == 202, started.text
    run_id = started.json()["id"]
    assert client.post("/api/slam-runs", json={"recording": "drive.lcm"}).status_code == 409

    def done() -> Any:
        run = client.get(f"/api/slam-runs/{run_id}").json()
        return run["state"] != "running" and run

    run = wait_for(done, 120.0)
    assert run["state"] == "done", run["message"]
    assert run["output"] == "drive.slam-1.lcm" and run["params"] == params
    listed = {r["name"]: r for r in client.get("/api/recordings").json()["recordings"]}
    made = listed["drive.slam-1.lcm"]
    original = listed["drive.lcm"]
    # the original's channels, but SLAM_POSE and SLAM_MAP are the run's: one pose per scan,
    # a keyframe each second of scans and the final map
    assert made["channels"]["LIDAR"] == original["channels"]["LIDAR"]
    assert made["channels"]["SLAM_POSE"]["messages"] == original["channels"]["LIDAR"]["messages"]
    assert made["channels"]["SLAM_MAP"]["messages"] == 4 + 1
    with Timeline(folder / "drive.slam-1.lcm") as timeline:
        assert timeline.state_at(0.01).grid is not None  # a map from the first scan on

    body = client.get("/api/slam-runs/compare", params={"a": "drive.lcm", "b": "drive.slam-1.lcm"})
    assert body.status_code == 200, body.text
    result = body.json()
    assert result["has_truth"]
    between = result["b_against_a"]
    assert between["count"] >= 2 and between["trans_mean_m"] >= 0.0
    for side in ("a_truth", "b_truth"):
        assert result[side]["relations"]["count"] >= 2
        assert result[side]["ate"]["aligned"] is True
    # the recorded SLAM follows odometry exactly here: against truth, no error at all
    assert result["a_truth"]["relations"]["trans_mean_m"] == pytest.approx(0.0, abs=1e-4)
    a, b = result["sides"]
    assert a["name"] == "drive.lcm" and len(b["trajectory"]) == len(a["trajectory"])
    assert b["map"]["cell_size_m"] > 0
    png = client.get("/api/recordings/drive.slam-1.lcm/map.png")
    assert png.status_code == 200 and png.content.startswith(b"\x89PNG")

    replay = client.post("/api/replay", json={"name": "drive.slam-1.lcm", "t_s": 1.0}).json()
    assert replay["has_map"] and replay["map_at_t"]
    client.delete("/api/replay")
    assert client.delete("/api/recordings/drive.slam-1.lcm").status_code == 204
    assert not (folder / "drive.slam-1.lcm.run.json").exists()


def test_bad_slam_runs_are_refused(client: TestClient, settings: Settings) -> None:
    folder = settings.recordings_folder()
    folder.mkdir(parents=True)
    write_drive(folder / "drive.lcm", 1.0)
    bad = client.post("/api/slam-runs", json={"recording": "drive.lcm", "params": {"nope": "1"}})
    assert bad.status_code == 422 and "unknown SLAM parameter" in bad.json()["detail"][0]["msg"]
    typed = {"recording": "drive.lcm", "params": {"map_quality": "lots"}}
    assert client.post("/api/slam-runs", json=typed).status_code == 422
    assert client.post("/api/slam-runs", json={"recording": "none.lcm"}).status_code == 404
    assert client.get("/api/slam-runs/99").status_code == 404
    params = {p["name"]: p for p in client.get("/api/slam-runs/params").json()}
    assert params["hole_width_mm"]["type"] == "float"


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e999", "NaN"])
def test_non_finite_slam_run_parameters_are_422_up_front(
    client: TestClient, settings: Settings, value: str
) -> None:
    """Issue 19.6: "nan", "inf", "1e999" were 202 and the run failed later."""
    folder = settings.recordings_folder()
    folder.mkdir(parents=True)
    write_drive(folder / "drive.lcm", 1.0)
    for name in ("hole_width_mm", "graph.loop_radius_m"):
        body = {"recording": "drive.lcm", "params": {name: value}}
        answer = client.post("/api/slam-runs", json=body)
        assert answer.status_code == 422, answer.text
        assert "finite" in answer.json()["detail"][0]["msg"]
    assert client.get("/api/slam-runs").json() == []  # none started
