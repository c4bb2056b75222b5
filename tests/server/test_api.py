"""REST API against a lifespan app on the test's own LCM bus: each endpoint, each bad input.

Published commands are checked by subscribing a second bus on the same URL; the bot's and the
nodes' messages are played by a publisher bus.
"""

from __future__ import annotations

import io
import math
import re
import time

import numpy as np
import pytest
import yaml
from fastapi.testclient import TestClient
from PIL import Image
from server_helpers import Recorder, wait_for

from botlab import codec
from botlab.bus import Bus
from botlab.codec import grid_to_lcm, pose_to_lcm
from botlab.messages import MapTiles
from botlab.types import OccupancyGrid, Pose2D
from lcmtypes import (
    exploration_cmd_t,
    exploration_status_t,
    guidance_status_t,
    mbot_slam_reset_t,
    motion_cmd_t,
    motion_status_t,
    odometry_config_t,
    odometry_status_t,
    path2D_t,
    pid_gains_t,
    planner_request_t,
    planner_status_t,
    pose2D_t,
    timestamp_t,
    twist2D_t,
)


def publish_map(bus: Bus, client: TestClient, width: int = 80, height: int = 60) -> None:
    """A 4 m x 3 m map with origin (-1, -0.5): x in [-1, 3), y in [-0.5, 2.5)."""
    cells = np.full((height, width), -100, dtype=np.int8)
    cells[0, :] = 120  # a wall along the lowest row
    cells[:10, :10] = 0  # an unknown corner
    bus.publish("SLAM_MAP", grid_to_lcm(OccupancyGrid(cells, -1.0, -0.5, 0.05, 3.0)))
    wait_for(lambda: client.get("/api/map").status_code == 200)


def test_state_reports_poses_rates_and_malformed_counts(client: TestClient, publisher: Bus) -> None:
    publisher.publish("MBOT_ODOMETRY", pose_to_lcm(Pose2D(1.0, 2.0, 0.5, 10.0)))
    publisher.publish_bytes("LIDAR", b"\x01\x02 not a lidar_t")
    publisher.publish("TRUE_POSE", twist2D_t())  # wrong type on a pose channel

    def ready() -> dict | None:
        body = client.get("/api/state").json()
        return body if body["dropped_total"] >= 2 and body["pose"] else None

    body = wait_for(ready)
    assert body["pose"]["source"] == "odometry"
    assert body["pose"]["x"] == pytest.approx(1.0) and body["pose"]["theta"] == pytest.approx(0.5)
    assert body["dropped"]["LIDAR"] == 1 and body["dropped"]["TRUE_POSE"] == 1
    assert "MBOT_ODOMETRY" in body["rates"] and body["nodes"] == []
    assert body["mission"] is None


def test_trajectory_json_and_tum(client: TestClient, publisher: Bus) -> None:
    for i in range(5):
        publisher.publish("SLAM_POSE", pose_to_lcm(Pose2D(0.1 * i, 0.0, math.pi / 2, float(i))))
    points = wait_for(
        lambda: len(p := client.get("/api/trajectory?source=slam").json()["points"]) == 5 and p
    )
    assert points[4] == pytest.approx([4.0, 0.4, 0.0, math.pi / 2], abs=1e-6)
    assert client.get("/api/trajectory").json()["source"] == "slam"
    tum = client.get("/api/trajectory?source=slam&format=tum").text.splitlines()
    assert tum[0].startswith("#") and len(tum) == 6
    t, x, _y, z, _qx, _qy, qz, qw = map(float, tum[5].split())
    assert (t, x, z) == pytest.approx((4.0, 0.4, 0.0))
    assert (qz, qw) == pytest.approx((math.sin(math.pi / 4), math.cos(math.pi / 4)))
    assert client.get("/api/trajectory?source=truth").json()["points"] == []
    assert client.get("/api/trajectory?source=gps").status_code == 422
    assert client.get("/api/trajectory?format=csv").status_code == 422


def test_map_endpoints_404_before_a_map_then_png_pgm_yaml(
    client: TestClient, publisher: Bus
) -> None:
    for path in ("/api/map", "/api/map.png", "/api/map.pgm", "/api/map.yaml"):
        response = client.get(path)
        assert response.status_code == 404 and "SLAM_MAP" in response.json()["detail"]
    publish_map(publisher, client)
    meta = client.get("/api/map").json()
    assert (meta["width"], meta["height"], meta["cell_size_m"]) == (80, 60, 0.05)
    assert meta["origin_x_m"] == -1.0 and meta["known_fraction"] == pytest.approx(1 - 100 / 4800)

    png = Image.open(io.BytesIO(client.get("/api/map.png").content))
    assert png.size == (80, 60) and png.mode == "L"

    pgm = client.get("/api/map.pgm").content
    assert pgm.startswith(b"P5\n80 60\n255\n")
    pixels = np.frombuffer(pgm[len(b"P5\n80 60\n255\n") :], dtype=np.uint8).reshape(60, 80)
    assert (pixels[-1, 10:] == 0).all()  # the wall at the lowest y is the image's bottom row
    assert pixels[-5, 5] == 205 and pixels[0, 40] == 254  # unknown corner, free space

    meta_yaml = yaml.safe_load(client.get("/api/map.yaml").text)
    assert meta_yaml["image"] == "map.pgm" and meta_yaml["resolution"] == 0.05
    assert meta_yaml["origin"] == [-1.0, -0.5, 0.0]
    assert meta_yaml["occupied_thresh"] > meta_yaml["free_thresh"] and meta_yaml["negate"] == 0


def test_goal_publishes_a_path_request_and_refuses_goals_outside_the_map(
    client: TestClient, publisher: Bus, recorder: Recorder
) -> None:
    requests = recorder.listen("PATH_REQUEST", planner_request_t)
    publish_map(publisher, client)
    response = client.post("/api/goal", json={"x": 1.5, "y": 1.0, "theta": 0.3})
    assert response.status_code == 202
    (request,) = recorder.wait("PATH_REQUEST")
    assert (request.goal.x, request.goal.y) == pytest.approx((1.5, 1.0))
    assert request.goal.theta == pytest.approx(0.3) and request.require_plan
    assert client.get("/api/goal").json()["goal"]["x"] == 1.5

    outside = client.post("/api/goal", json={"x": 3.0 + 50.5, "y": 1.0})
    assert outside.status_code == 422
    detail = outside.json()["detail"][0]["msg"]
    assert "outside the map, 50.5 m beyond its known part" in detail
    assert "x -1.000 ... 3.000 m" in detail and "up to 50.0 m beyond it" in detail
    for bad in ({"x": 1.0}, {"x": "a", "y": 0}, {"x": 1, "y": 1, "extra": 2}):
        assert client.post("/api/goal", json=bad).status_code == 422
    assert (
        client.post(
            "/api/goal", content=b"{nope", headers={"content-type": "application/json"}
        ).status_code
        == 422
    )
    assert len(requests) == 1
    beyond = client.post("/api/goal", json={"x": 28.0, "y": 1.0})  # 25 m beyond: planned to
    assert beyond.status_code == 202
    recorder.wait("PATH_REQUEST", 2)


def test_goal_without_theta_faces_the_goal_and_delete_stops(
    client: TestClient, publisher: Bus, recorder: Recorder
) -> None:
    recorder.listen("PATH_REQUEST", planner_request_t)
    recorder.listen("CONTROLLER_PATH", path2D_t)
    recorder.listen("MBOT_VEL_CMD", twist2D_t)
    publisher.publish("MBOT_ODOMETRY", pose_to_lcm(Pose2D(0.0, 0.0, 0.0, 1.0)))
    wait_for(lambda: client.get("/api/state").json()["pose"])
    assert client.post("/api/goal", json={"x": 0.0, "y": 2.0}).status_code == 202
    (request,) = recorder.wait("PATH_REQUEST")
    assert request.goal.theta == pytest.approx(math.pi / 2)
    assert client.delete("/api/goal").json() == {"goal": None}
    (path,) = recorder.wait("CONTROLLER_PATH")
    assert path.path_length == 0
    (vel,) = recorder.wait("MBOT_VEL_CMD")
    assert (vel.vx, vel.wz) == (0.0, 0.0)


def _status(result_or_state: int, goal: Pose2D, kind: type) -> object:
    msg = kind()
    if kind is planner_status_t:
        msg.result = result_or_state
    else:
        msg.state = result_or_state
    msg.goal = pose_to_lcm(goal)
    return msg


def test_waypoint_mission_runs_through_planner_and_guidance(
    client: TestClient, publisher: Bus, recorder: Recorder
) -> None:
    recorder.listen("PATH_REQUEST", planner_request_t)
    body = {"waypoints": [{"x": 1.0, "y": 0.0}, {"x": 1.0, "y": 1.0, "theta": 1.0}]}
    created = client.post("/api/missions", json=body)
    assert created.status_code == 201
    mission_id = created.json()["id"]
    assert created.json()["state"] == "active"
    recorder.wait("PATH_REQUEST")
    for goal in (Pose2D(1.0, 0.0), Pose2D(1.0, 1.0, 1.0)):
        publisher.publish("PLANNER_STATUS", _status(1, goal, planner_status_t))
        publisher.publish("GUIDANCE_STATUS", _status(1, goal, guidance_status_t))
        publisher.publish("GUIDANCE_STATUS", _status(3, goal, guidance_status_t))
        wait_for(
            lambda g=goal: (
                client.get(f"/api/missions/{mission_id}").json()["current"] != 0 or g.y == 1.0
            )
        )
    done = wait_for(
        lambda: (
            (m := client.get(f"/api/missions/{mission_id}").json())["state"] == "succeeded" and m
        )
    )
    assert done["progress"] == 1.0 and all(w["reached"] for w in done["waypoints"])
    requests = recorder.wait("PATH_REQUEST", 2)
    assert (requests[1].goal.x, requests[1].goal.y, requests[1].goal.theta) == pytest.approx(
        (1.0, 1.0, 1.0)
    )
    assert [m["id"] for m in client.get("/api/missions").json()] == [mission_id]


def test_mission_bad_input_unknown_ids_and_cancel(
    client: TestClient, publisher: Bus, recorder: Recorder
) -> None:
    paths = recorder.listen("CONTROLLER_PATH", path2D_t)
    assert client.post("/api/missions", json={"waypoints": []}).status_code == 422
    assert client.post("/api/missions", json={"waypoints": [{"x": 1}]}).status_code == 422
    assert client.post("/api/missions", json={"kind": "dance"}).status_code == 422
    publish_map(publisher, client)
    outside = client.post(
        "/api/missions", json={"waypoints": [{"x": 0, "y": 0}, {"x": 60, "y": 0}]}
    )
    assert outside.status_code == 422 and "waypoint 1" in outside.json()["detail"][0]["msg"]
    assert client.get("/api/missions/m999").status_code == 404
    assert client.delete("/api/missions/m999").status_code == 404
    mission_id = client.post("/api/missions", json={"waypoints": [{"x": 0, "y": 0}]}).json()["id"]
    cancelled = client.delete(f"/api/missions/{mission_id}").json()
    assert cancelled["state"] == "cancelled"
    recorder.wait("CONTROLLER_PATH")
    assert paths[-1].path_length == 0


def test_explore_mission_sends_start_and_tracks_exploration_status(
    client: TestClient, publisher: Bus, recorder: Recorder
) -> None:
    recorder.listen("EXPLORATION_CMD", exploration_cmd_t)
    created = client.post("/api/missions", json={"kind": "explore", "return_home": True}).json()
    (cmd,) = recorder.wait("EXPLORATION_CMD")
    assert cmd.command == exploration_cmd_t.START and cmd.return_home
    for state, status in ((1, 0), (3, 1)):
        msg = exploration_status_t()
        msg.state, msg.status = state, status
        publisher.publish("EXPLORATION_STATUS", msg)
        wait_for(lambda s=state: client.get("/api/state").json()["exploration"] is not None and s)
    done = wait_for(
        lambda: (
            (m := client.get(f"/api/missions/{created['id']}").json())["state"] == "succeeded" and m
        )
    )
    assert done["kind"] == "explore"
    assert (
        client.post(
            "/api/missions", json={"kind": "explore", "waypoints": [{"x": 1, "y": 1}]}
        ).status_code
        == 422
    )


def test_motion_velocity_and_stop(client: TestClient, recorder: Recorder) -> None:
    motions = recorder.listen("MOTION_CMD", motion_cmd_t)
    velocities = recorder.listen("MBOT_VEL_CMD", twist2D_t)
    forward = client.post("/api/motion", json={"forward_m": 1.0, "speed": 0.2})
    assert forward.status_code == 202
    turn = client.post("/api/motion", json={"turn_rad": -math.pi / 2}).json()
    assert turn["id"] == forward.json()["id"] + 1
    msgs = recorder.wait("MOTION_CMD", 2)
    assert (msgs[0].kind, msgs[0].distance_m, msgs[0].speed) == pytest.approx((1, 1.0, 0.2))
    assert (msgs[1].kind, msgs[1].angle_rad) == pytest.approx((2, -math.pi / 2))
    for bad in (
        {"forward_m": 1, "turn_rad": 1},
        {},
        {"forward_m": 1e9},
        {"turn_rad": 1, "speed": -1},
    ):
        assert client.post("/api/motion", json=bad).status_code == 422

    assert client.post("/api/velocity", json={"vx": 0.3, "wz": -0.5}).status_code == 202
    (vel,) = recorder.wait("MBOT_VEL_CMD")
    assert (vel.vx, vel.wz) == pytest.approx((0.3, -0.5)) and vel.vy == 0.0
    too_fast = client.post("/api/velocity", json={"vx": 50.0})
    assert too_fast.status_code == 422 and "limits" in too_fast.json()["detail"][0]["msg"]
    assert client.post("/api/velocity", json={"wz": 1}).status_code == 422

    assert client.post("/api/stop").status_code == 200
    wait_for(lambda: len(motions) == 3 and len(velocities) >= 2)
    assert motions[-1].kind == motion_cmd_t.STOP
    assert all((v.vx, v.wz) == (0.0, 0.0) for v in velocities[1:])


def test_pid_get_post_and_bad_gains(client: TestClient, publisher: Bus, recorder: Recorder) -> None:
    recorder.listen("PID_GAINS_SET", pid_gains_t)
    assert client.get("/api/pid").json() == {
        "left": None,
        "right": None,
        "reported": False,
        "t": None,
    }
    wheel = {"kp": 1.5, "ki": 0.25, "kd": 0.0, "trim": 0.9, "integral_limit": 0.5}
    assert (
        client.post("/api/pid", json={"left": wheel, "right": {**wheel, "kp": 2.0}}).status_code
        == 202
    )
    (sent,) = recorder.wait("PID_GAINS_SET")
    assert list(sent.kp) == [1.5, 2.0] and list(sent.trim) == pytest.approx([0.9, 0.9])
    publisher.publish("PID_GAINS", sent)  # the bot reports what it now uses
    gains = wait_for(lambda: (g := client.get("/api/pid").json())["reported"] and g)
    assert gains["right"]["kp"] == 2.0 and gains["left"]["trim"] == pytest.approx(0.9)
    assert (
        client.post("/api/pid", json={"left": {**wheel, "kp": -1}, "right": wheel}).status_code
        == 422
    )
    assert client.post("/api/pid", json={"left": wheel}).status_code == 422


def test_calibration_sends_odometry_config_and_shows_status(
    client: TestClient, publisher: Bus, recorder: Recorder
) -> None:
    recorder.listen("ODOMETRY_CONFIG", odometry_config_t)
    assert client.get("/api/calibration").json() == {"status": None}
    body = {"c_left": 1.02, "c_right": 0.98, "track_m": 0.081, "gyrodometry_enabled": False}
    assert client.post("/api/calibration", json=body).status_code == 202
    (cfg,) = recorder.wait("ODOMETRY_CONFIG")
    assert (cfg.c_left, cfg.c_right, cfg.track_m) == pytest.approx((1.02, 0.98, 0.081))
    assert not cfg.gyrodometry_enabled
    assert client.post("/api/calibration", json={"c_left": -1}).status_code == 422
    status = odometry_status_t()
    status.c_left, status.track_m, status.bias_calibrated = 1.02, 0.081, True
    publisher.publish("ODOMETRY_STATUS", status)
    shown = wait_for(lambda: client.get("/api/calibration").json()["status"])
    assert shown["c_left"] == pytest.approx(1.02) and shown["bias_calibrated"] is True


def test_set_pose_moves_odometry_and_relocates_slam_without_clearing_its_map(
    client: TestClient, recorder: Recorder
) -> None:
    recorder.listen("MBOT_ODOMETRY_RESET", pose2D_t)
    recorder.listen("SLAM_INITIAL_POSE", pose2D_t)
    system_resets = recorder.listen("MBOT_SYSTEM_RESET", mbot_slam_reset_t)
    assert client.post("/api/pose", json={"x": 1.0, "y": -0.5, "theta": 3.0}).status_code == 202
    (reset,) = recorder.wait("MBOT_ODOMETRY_RESET")
    assert (reset.x, reset.y, reset.theta) == pytest.approx((1.0, -0.5, 3.0))
    (slam,) = recorder.wait("SLAM_INITIAL_POSE")
    assert (slam.x, slam.y, slam.theta) == pytest.approx((1.0, -0.5, 3.0))
    time.sleep(0.3)
    assert system_resets == []  # the map is never cleared by a pose
    assert client.post("/api/pose", json={"x": 1.0, "y": 0}).status_code == 422


def test_a_set_pose_keeps_the_truth_where_it_is(client: TestClient, publisher: Bus) -> None:
    """The estimate jumps, the map frame does not: truth is not re-aligned to the new estimate."""
    from botlab.codec import POSE

    state = client.app.state.runtime.state  # type: ignore[attr-defined]
    for k in range(5):  # SLAM and truth together: the alignment is fixed from them
        t = 1.0 + 0.02 * k
        publisher.send("TRUE_POSE", POSE, Pose2D(3.0 + 0.01 * k, 2.0, 0.0, t))
        publisher.send("SLAM_POSE", POSE, Pose2D(0.01 * k, 0.0, 0.0, t))
    wait_for(lambda: state.truth_alignment.source == "slam")
    aligned = state.truth_alignment.map_from_world
    assert client.post("/api/pose", json={"x": 0.0, "y": 0.0, "theta": 2.8}).status_code == 202
    assert state.truth_alignment.map_from_world == aligned
    assert client.get("/api/trajectory?source=truth").json()["points"]  # truth's trace stays
    assert client.get("/api/trajectory?source=slam").json()["points"] == []


def test_the_pose_fit_compares_the_scan_at_a_proposed_pose_with_the_current_one(
    client: TestClient, publisher: Bus
) -> None:
    from botlab.codec import GRID, POSE, SCAN
    from botlab.types import LidarScan

    cells = np.full((60, 60), -127, dtype=np.int8)  # a 3 m room of 5 cm cells
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = 127
    publisher.send("SLAM_MAP", GRID, OccupancyGrid(cells, 0.0, 0.0, 0.05, 1.0))
    publisher.send("SLAM_POSE", POSE, Pose2D(1.0, 1.5, 0.0, 1.0))
    thetas = np.linspace(-np.pi / 2, np.pi / 2, 91)  # the walls ahead and at the sides
    c, s = np.cos(thetas), np.sin(thetas)
    with np.errstate(divide="ignore"):
        to_x = np.where(c > 1e-9, (2.975 - 1.0) / c, np.inf)
        to_y = np.where(s > 0, (2.975 - 1.5) / s, np.where(s < 0, (0.025 - 1.5) / s, np.inf))
    ranges = np.minimum(to_x, to_y)
    publisher.send("LIDAR", SCAN, LidarScan(1.0, ranges, thetas, np.full(91, 1.0)))
    wait_for(lambda: client.get("/api/map").status_code == 200)
    here = wait_for(
        lambda: (f := client.get("/api/pose/fit?x=1&y=1.5&theta=0").json())["new_fit"] and f
    )
    assert here["new_fit"] > 0.9 and here["current_fit"] > 0.9 and not here["much_worse"]
    turned = client.get(f"/api/pose/fit?x=1&y=1.5&theta={math.radians(160)}").json()
    assert turned["new_fit"] < 0.5 and turned["much_worse"]
    assert client.get("/api/pose/fit?x=nan&y=0&theta=0").status_code == 422


def test_umbmark_is_refused_where_its_squares_meet_a_wall(
    client: TestClient, publisher: Bus
) -> None:
    from botlab.codec import GRID, POSE

    cells = np.full((60, 60), -127, dtype=np.int8)  # 3 m x 3 m, a wall at x = 1.5 m
    cells[:, 30] = 127
    publisher.send("SLAM_MAP", GRID, OccupancyGrid(cells, 0.0, 0.0, 0.05, 1.0))
    publisher.send("SLAM_POSE", POSE, Pose2D(1.0, 1.5, 0.0, 1.0))
    wait_for(lambda: client.get("/api/map").status_code == 200)
    wait_for(lambda: client.get("/api/state").json()["pose"]["source"] == "slam")
    refused = client.post("/api/workbench/umbmark", json={"runs": 1, "side_m": 1.0})
    assert refused.status_code == 409
    assert "do not fit here" in refused.json()["detail"] and "wall" in refused.json()["detail"]
    small = client.post("/api/workbench/umbmark", json={"runs": 1, "side_m": 0.3})
    assert "do not fit" not in small.text  # 0.3 m squares fit (whatever the bench answers)


def test_nodes_unknown_and_bad_action(client: TestClient) -> None:
    assert client.get("/api/nodes").json() == []
    missing = client.post("/api/nodes/slam/start")
    assert missing.status_code == 404 and "slam" in missing.json()["detail"]
    assert client.get("/api/nodes/slam").status_code == 404


def test_the_server_never_publishes_timesync(client: TestClient, recorder: Recorder) -> None:
    sync = recorder.listen("MBOT_TIMESYNC", timestamp_t)
    moves = recorder.listen("MOTION_CMD", motion_cmd_t)
    client.post("/api/stop")
    client.post("/api/velocity", json={"vx": 0.1})
    client.post("/api/pose", json={"x": 0, "y": 0, "theta": 0})
    recorder.wait("MOTION_CMD")
    assert moves and sync == []


def test_openapi_and_dashboard_are_served(client: TestClient) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    for path in ("/api/state", "/api/goal", "/api/missions/{mission_id}", "/api/map.pgm"):
        assert path in paths
    index = client.get("/")
    assert index.status_code == 200 and "<html" in index.text.lower()
    # the docs pages load only what this server serves (they work with no internet)
    for page in ("/docs", "/redoc"):
        html = client.get(page)
        assert html.status_code == 200
        refs = re.findall(r'(?:src|href|spec-url)="([^"]+)"|url: \'([^\']+)\'', html.text)
        urls = [a or b for a, b in refs]
        assert urls and not [u for u in urls if "//" in u], urls
        for url in urls:
            assert client.get("/" + url).status_code == 200, url


def test_nan_from_a_node_is_null_not_an_error(client: TestClient, publisher: Bus) -> None:
    status = guidance_status_t()
    status.state = 1
    status.distance_to_goal_m = float("nan")
    publisher.publish("GUIDANCE_STATUS", status)
    motion = motion_status_t()
    motion.kind, motion.state, motion.remaining = 1, 1, float("inf")
    publisher.publish("MOTION_STATUS", motion)
    body = wait_for(
        lambda: (s := client.get("/api/state").json())["guidance"] and s["motion"] and s
    )
    assert body["guidance"]["distance_to_goal_m"] is None
    assert body["motion"]["kind"] == "forward" and body["motion"]["remaining"] is None
    assert body["dropped_total"] == 0
    with client.websocket_connect("/ws") as ws:
        kinds = set()
        for _ in range(20):
            frame = ws.receive_json()
            kinds.add(frame["type"])
            if {"motion", "status"} <= kinds:
                break
        assert {"motion", "status"} <= kinds


def test_return_home_appends_the_start_pose(
    client: TestClient, publisher: Bus, recorder: Recorder
) -> None:
    body = {"waypoints": [{"x": 1.0, "y": 0.0}], "return_home": True}
    refused = client.post("/api/missions", json=body)
    assert refused.status_code == 422 and "needs a pose" in refused.json()["detail"][0]["msg"]
    publisher.publish("MBOT_ODOMETRY", pose_to_lcm(Pose2D(0.25, -0.5, 1.0, 1.0)))
    wait_for(lambda: client.get("/api/state").json()["pose"])
    mission = client.post("/api/missions", json=body).json()
    last = mission["waypoints"][-1]
    assert len(mission["waypoints"]) == 2
    assert (last["x"], last["y"], last["theta"]) == pytest.approx((0.25, -0.5, 1.0))


def test_a_goal_sent_by_another_node_is_shown(client: TestClient, publisher: Bus) -> None:
    request = planner_request_t()
    request.goal = pose_to_lcm(Pose2D(2.0, -1.0, 0.5))
    publisher.publish("PATH_REQUEST", request)  # e.g. the explorer's frontier goal
    goal = wait_for(lambda: client.get("/api/goal").json()["goal"])
    assert (goal["x"], goal["y"], goal["theta"]) == pytest.approx((2.0, -1.0, 0.5))


def test_a_goal_no_planner_answered_is_sent_again(
    client: TestClient, publisher: Bus, recorder: Recorder
) -> None:
    requests = recorder.listen("PATH_REQUEST", planner_request_t)
    missions = client.app.state.runtime.missions  # type: ignore[attr-defined]
    now = [time.time()]
    missions.clock = lambda: now[0]  # the mission clock, stepped by the test
    assert client.post("/api/goal", json={"x": 0.5, "y": 0.5}).status_code == 202
    recorder.wait("PATH_REQUEST")
    now[0] += 2.5  # no answer since
    missions.tick()
    recorder.wait("PATH_REQUEST", 2)
    # the planner answers (it moved the goal a little): no more re-sends
    publisher.publish("PLANNER_STATUS", _status(1, Pose2D(0.52, 0.5), planner_status_t))
    wait_for(lambda: client.get("/api/state").json()["planner"])
    now[0] += 2.5
    missions.tick()
    time.sleep(0.3)
    assert len(requests) == 2
    assert all((r.goal.x, r.goal.y) == pytest.approx((0.5, 0.5)) for r in requests)
    # the goal is a mission of its own, listed by the API (and not shown as the mission)
    goal_missions = [m for m in client.get("/api/missions").json() if m["kind"] == "goal"]
    assert len(goal_missions) == 1 and goal_missions[0]["state"] == "active"
    assert client.get("/api/state").json()["mission"] is None


def test_the_map_grows_from_slam_map_tiles(client: TestClient, publisher: Bus) -> None:
    side, cell = 32, 0.05
    wall = np.full((side, side), -100, dtype=np.int8)
    wall[:, -1] = 120

    def publish_tiles(keys: list[tuple[int, int]], generation: int = 1) -> None:
        tiles = MapTiles(
            generation=generation,
            cleared=True,
            tile_count=len(keys),
            origin_x_m=0.0,
            origin_y_m=0.0,
            cell_size_m=cell,
            tile_x=np.array([k[0] for k in keys], dtype=np.int32),
            tile_y=np.array([k[1] for k in keys], dtype=np.int32),
            cells=np.stack([wall] * len(keys)),
            t=1.0,
        )
        publisher.publish_bytes("SLAM_MAP_TILES", codec.MAP_TILES.encode(tiles))

    def extent() -> tuple[float, float] | None:
        response = client.get("/api/map")
        if response.status_code != 200:
            return None
        meta = response.json()
        return meta["origin_x_m"], meta["origin_x_m"] + meta["width"] * meta["cell_size_m"]

    # the ground station came up while SLAM ran: a whole map first (its corner on the tiles'
    # lattice), then the first tiles message: the map shown is all of it, not one tile
    known = np.full((side, 3 * side), -100, dtype=np.int8)
    known[:, 2 * side :] = 120
    publisher.publish("SLAM_MAP", grid_to_lcm(OccupancyGrid(known, -side * cell, 0.0, cell, 0.5)))
    wait_for(extent)
    publish_tiles([(0, 0)])

    def shown_cells() -> np.ndarray | None:
        """The map's known cells (the PNG crops them with 4 more each side), row 0 = lowest y."""
        png = Image.open(io.BytesIO(client.get("/api/map.png").content))
        if png.size != (3 * side + 8, side + 8):
            return None
        return np.asarray(png)[::-1][4:-4, 4:-4]

    (pixels,) = wait_for(
        lambda: (p := shown_cells()) is not None and (p[:, 2 * side - 1] < 128).all() and [p]
    )
    assert (pixels[:, :side] == 128 + 100).all()  # the SLAM_MAP's tile -1: free
    assert (pixels[:, 2 * side - 1] == 128 - 120).all()  # the tile sent: its wall column
    assert (pixels[:, side : 2 * side - 1] == 128 + 100).all()
    assert (pixels[:, 2 * side :] == 128 - 120).all()  # the SLAM_MAP's tile 1: walls
    first = wait_for(extent)
    assert first[0] < -side * cell and first[1] > 2 * side * cell
    publish_tiles([(0, 0), (8, 0)])  # 12.8 m east: the map grows to hold it
    grown = wait_for(lambda: (e := extent()) is not None and e[1] > 9 * side * cell and e)
    assert grown[0] <= first[0]
    assert client.post("/api/goal", json={"x": 12.0 + 40.0, "y": 0.5}).status_code == 202
    far = client.post("/api/goal", json={"x": 9 * side * cell + 50.5, "y": 0.5})
    assert far.status_code == 422
    assert "50.5 m beyond its known part" in far.json()["detail"][0]["msg"]
    publisher.publish_bytes("SLAM_MAP_TILES", b"\x00 not map tiles")
    wait_for(lambda: client.get("/api/state").json()["dropped"].get("SLAM_MAP_TILES") == 1)


def test_clearing_the_goal_cancels_the_planners_goal_too(
    client: TestClient, publisher: Bus, recorder: Recorder
) -> None:
    requests = recorder.listen("PATH_REQUEST", planner_request_t)
    # a BotLab planner answers (PLANNER_STATUS): it is told to forget the goal, or it would
    # replan on the next map and guidance would drive off again
    publisher.publish("PLANNER_STATUS", _status(planner_status_t.IDLE, Pose2D(), planner_status_t))
    wait_for(lambda: client.get("/api/state").json()["planner"])
    assert client.post("/api/goal", json={"x": 0.5, "y": 0.5}).status_code == 202
    wait_for(lambda: client.get("/api/goal").json()["goal"])
    client.delete("/api/goal")
    cancel = wait_for(lambda: [r for r in requests if math.isnan(r.goal.x)])
    assert cancel and not cancel[0].require_plan
    # the cancel comes back on the bus: no goal shown, and no dropped message counted
    assert client.get("/api/goal").json() == {"goal": None}
    assert client.get("/api/state").json()["dropped"].get("PATH_REQUEST", 0) == 0


def test_set_pose_pauses_guidance_until_resume(
    client: TestClient, publisher: Bus, recorder: Recorder
) -> None:
    requests = recorder.listen("PATH_REQUEST", planner_request_t)
    paths = recorder.listen("CONTROLLER_PATH", path2D_t)
    created = client.post("/api/missions", json={"waypoints": [{"x": 1.0, "y": 1.0}]}).json()
    wait_for(lambda: requests)
    assert client.post("/api/pose", json={"x": 0.2, "y": 0.1, "theta": 0.0}).status_code == 202
    wait_for(lambda: paths and paths[-1].path_length == 0)
    state = wait_for(lambda: (s := client.get("/api/state").json())["paused"] and s)
    assert state["paused"] == "the pose estimate was set"
    assert client.get(f"/api/missions/{created['id']}").json()["paused"] is True
    sent = len(requests)
    resumed = client.post("/api/missions/resume").json()
    assert resumed["resumed"] is True and resumed["mission"]["id"] == created["id"]
    again = wait_for(lambda: len(requests) > sent and requests[-1])
    assert (again.goal.x, again.goal.y) == pytest.approx((1.0, 1.0))
    assert wait_for(lambda: client.get("/api/state").json()["paused"] == "")
    assert client.post("/api/missions/resume").json()["resumed"] is False  # nothing paused


def test_diagnostics_become_alerts_and_exploration_figures_reach_the_state(
    client: TestClient, publisher: Bus
) -> None:
    from botlab import codec as codecs
    from botlab.codes import DiagnosticLevel
    from botlab.messages import Diagnostic, ExplorationProgress

    report = Diagnostic("slam", "match", DiagnosticLevel.ERROR, "SLAM is lost", 1)
    publisher.send("DIAGNOSTICS", codecs.DIAGNOSTIC, report)
    alerts = wait_for(lambda: {a["key"]: a for a in client.get("/api/alerts").json()})
    assert alerts["slam:match"]["level"] == "error" and alerts["slam:match"]["source"] == "slam"
    progress = ExplorationProgress(known_free_m2=4.25, frontiers=3, goal_distance_m=1.5)
    publisher.send("EXPLORATION_PROGRESS", codecs.EXPLORATION_PROGRESS, progress)
    shown = wait_for(lambda: client.get("/api/state").json()["exploration_progress"])
    assert shown["known_free_m2"] == 4.25 and shown["frontiers"] == 3
    assert shown["goal_travel_m"] is None  # NaN: no goal travel known


def test_map_png_is_cropped_to_the_known_area(client: TestClient, publisher: Bus) -> None:
    cells = np.zeros((200, 300), dtype=np.int8)  # 15 m x 10 m, mostly unknown
    cells[50:70, 100:140] = -100  # a known room of 40 x 20 cells ...
    cells[50, 100:140] = 120  # ... with a wall
    publisher.publish("SLAM_MAP", grid_to_lcm(OccupancyGrid(cells, -5.0, -2.0, 0.05, 1.0)))
    wait_for(lambda: client.get("/api/map").status_code == 200)
    response = client.get("/api/map.png")
    png = Image.open(io.BytesIO(response.content))
    assert png.size == (40 + 8, 20 + 8)  # the known cells and 4 more on each side
    x0, y0 = (float(v) for v in response.headers["x-map-origin"].split(","))
    assert (x0, y0) == pytest.approx((-5.0 + 96 * 0.05, -2.0 + 46 * 0.05))
    assert float(response.headers["x-map-cell-size"]) == pytest.approx(0.05)
    pixels = np.asarray(png)
    assert pixels[-5, 10] < 50 and pixels[-6, 10] > 200  # the wall's row (north up), free above
    whole = Image.open(io.BytesIO(client.get("/api/map.png?full=true").content))
    assert whole.size == (300, 200)


def test_the_inspector_shows_a_channels_latest_message_with_units_and_a_field_over_time(
    client: TestClient, publisher: Bus
) -> None:
    from botlab.codec import POSE

    for k in range(5):
        publisher.send("SLAM_POSE", POSE, Pose2D(0.1 * k, -0.2, 0.5, 1.0 + k))
    wait_for(lambda: client.get("/api/inspect/SLAM_POSE").status_code == 200)
    body = wait_for(
        lambda: (
            (b := client.get("/api/inspect/SLAM_POSE?field=x").json())
            and len(b["series"]) == 5
            and b
        )
    )
    assert body["type"] == "pose2D_t" and body["received"] == 5 and body["size_bytes"] > 0
    assert body["message"]["x"] == pytest.approx(0.4) and body["message"]["theta"] == pytest.approx(
        0.5
    )
    assert body["units"]["x"] == "m" and body["units"]["theta"] == "rad"
    assert [v for _, v in body["series"]] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    listed = {c["channel"]: c for c in client.get("/api/inspect").json()}
    assert listed["SLAM_POSE"]["received"] == 5
    assert client.get("/api/inspect/NOTHING_HERE").status_code == 404
    assert client.get("/api/inspect/SLAM_POSE?field=x;drop").status_code == 422
    assert client.get("/api/inspect/SLAM_POSE?field=nope").json()["series"] == []
