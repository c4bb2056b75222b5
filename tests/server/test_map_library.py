"""Maps saved and loaded by name (`/api/maps`): saved from SLAM_MAP as a map_server pair,
loaded as SLAM's localization map, never outside the data directory."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient
from server_helpers import Recorder, wait_for

from botlab.codec import grid_to_lcm
from botlab.types import OccupancyGrid
from lcmtypes import mbot_slam_reset_t, pose2D_t
from server.core.config import Settings
from server.slam.mapio import read_map


def test_save_list_load_and_delete_a_map(
    client: TestClient, settings: Settings, publisher: object, recorder: Recorder
) -> None:
    assert client.post("/api/maps", json={"name": "lab"}).status_code == 404  # no map yet
    cells = np.zeros((40, 60), np.int8)
    cells[:, :3], cells[10:30, 10:50] = 127, -127
    publisher.publish("SLAM_MAP", grid_to_lcm(OccupancyGrid(cells, -1.0, -0.5, 0.05, 1.0)))  # type: ignore[attr-defined]
    wait_for(lambda: client.get("/api/map").status_code == 200)
    saved = client.post("/api/maps", json={"name": "lab"})
    assert saved.status_code == 201, saved.text
    assert (saved.json()["width"], saved.json()["height"]) == (60, 40)
    assert client.post("/api/maps", json={"name": "lab"}).status_code == 409
    assert client.post("/api/maps", json={"name": "lab", "overwrite": True}).status_code == 201
    back = read_map(settings.data_dir / "maps" / "lab" / "map.yaml")
    assert np.array_equal(np.sign(back.cells), np.sign(cells))
    assert (back.origin_x_m, back.cell_size_m) == pytest.approx((-1.0, 0.05))
    (listed,) = client.get("/api/maps").json()["maps"]
    assert listed["name"] == "lab"
    # issue 19.10: no absolute path of the server's disk to a reader
    assert listed["yaml_path"] == "maps/lab/map.yaml" and str(settings.data_dir) not in str(listed)

    resets = recorder.listen("MBOT_SYSTEM_RESET", mbot_slam_reset_t)
    assert client.post("/api/maps/lab/load", json={}).status_code == 202
    (reset,) = recorder.wait("MBOT_SYSTEM_RESET")
    assert reset.slam_mode == mbot_slam_reset_t.LOCALIZATION_ONLY
    assert reset.slam_map_location.endswith("maps/lab/map.yaml")
    assert client.post("/api/maps/nope/load", json={}).status_code == 404
    assert client.delete("/api/maps/lab").status_code == 200
    assert client.get("/api/maps").json()["maps"] == []
    assert len(resets) == 1


def test_map_names_never_leave_the_data_directory(client: TestClient) -> None:
    for name in ("../../etc", ".hidden", "a/b", "x" * 65, ""):
        response = client.post("/api/maps", json={"name": name})
        assert response.status_code == 422, name
    assert client.post("/api/maps/..%2F..%2Fetc/load", json={}).status_code >= 400
    assert client.delete("/api/maps/.hidden").status_code == 422


def test_new_map_is_a_deliberate_reset_with_the_robot_at_the_origin(
    client: TestClient, recorder: Recorder
) -> None:
    recorder.listen("MBOT_SYSTEM_RESET", mbot_slam_reset_t)
    recorder.listen("MBOT_ODOMETRY_RESET", pose2D_t)
    assert client.post("/api/slam/new-map", json={}).status_code == 202
    (reset,) = recorder.wait("MBOT_SYSTEM_RESET")
    assert reset.slam_mode == mbot_slam_reset_t.FULL_SLAM and not reset.retain_pose
    (odometry,) = recorder.wait("MBOT_ODOMETRY_RESET")
    assert (odometry.x, odometry.y, odometry.theta) == (0.0, 0.0, 0.0)
