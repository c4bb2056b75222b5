"""The 3D view: its pure helpers, and a real viser server driven by a client speaking viser's
wire protocol (msgpack messages over a websocket, subprotocol `viser-v<version>`)."""

from __future__ import annotations

import asyncio
import math
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable
from typing import Any

import msgspec
import numpy as np
import pytest
import websockets
from viser_client import floor_click_message, viser_client, viser_messages

from botlab.types import LidarScan, OccupancyGrid, Pose2D
from server.core.security import AccessPolicy, cookie_name
from server.feed.viz3d import (
    CAMERA_FOV_RAD,
    Viz3D,
    camera_fit,
    floor_hit,
    follow_camera,
    grid_image,
    known_box,
    polyline_segments,
    scan_points,
    wall_points,
    yaw_wxyz,
)
from server.station.state import GroundState


def test_grid_image_shades_free_unknown_occupied_and_keeps_row_order() -> None:
    cells = np.array([[-127, 0, 127], [127, 127, 127]], dtype=np.int8)
    img = grid_image(cells)
    assert img.shape == (2, 3, 3) and img.dtype == np.uint8
    free, unknown, occupied = (int(img[0, i].sum()) for i in range(3))
    assert free > unknown > occupied
    # row 0 (lowest y) stays row 0: viser draws image row 0 at the plane's -y edge
    assert (img[1] == img[0, 2]).all()


def test_the_camera_frames_the_known_map_not_the_whole_grid() -> None:
    cells = np.zeros((400, 400), dtype=np.int8)  # a 20 m grid at 5 cm ...
    cells[180:220, 150:230] = -100  # ... of which 4 m x 2 m are known
    box = known_box(cells, -10.0, -10.0, 0.05)
    assert box == pytest.approx((-2.5, -1.0, 1.5, 1.0))
    assert known_box(np.zeros((3, 3), dtype=np.int8), 0.0, 0.0, 0.05) is None
    position, look_at = camera_fit(box)
    assert look_at == pytest.approx((-0.5, 0.0, 0.0))
    eye, view = np.array(position), np.array(look_at) - np.array(position)
    assert eye[1] < look_at[1] and eye[2] > 0  # from the south, above
    assert math.degrees(math.atan2(view[2] * -1, math.hypot(view[0], view[1]))) == pytest.approx(48)
    for aspect in (16 / 9, 1.0, 0.6):
        position, look_at = camera_fit(box, aspect=aspect)
        eye, view = np.array(position), np.array(look_at) - np.array(position)
        forward = view / np.linalg.norm(view)
        right = np.array([1.0, 0.0, 0.0])
        up = np.cross(right, forward)
        tan_v = math.tan(CAMERA_FOV_RAD / 2)
        spread_h, spread_v = [], []
        for x in (box[0], box[2]):  # type: ignore[index]
            for y in (box[1], box[3]):  # type: ignore[index]
                ray = np.array([x, y, 0.0]) - eye
                depth = ray @ forward
                spread_h.append(ray @ right / depth / (tan_v * aspect))
                spread_v.append(ray @ up / depth / tan_v)
        # every known corner is in view, and the map fills it along its tighter side (it filled
        # about a quarter of the view before: half of each side)
        assert max(map(abs, spread_h + spread_v)) <= 1.0
        fill_h = (max(spread_h) - min(spread_h)) / 2
        fill_v = (max(spread_v) - min(spread_v)) / 2
        assert max(fill_h, fill_v) >= 0.9, (aspect, fill_h, fill_v)


def test_following_moves_the_camera_without_turning_it() -> None:
    position, look_at = follow_camera((1.0, -3.0, 4.0), (1.0, 0.0, 0.0), (2.5, 0.5))
    assert look_at == (2.5, 0.5, 0.0) and position == pytest.approx((2.5, -2.5, 4.0))


def test_floor_hit_intersects_z0_and_refuses_rays_that_miss() -> None:
    assert floor_hit((1.0, 2.0, 5.0), (0.0, 0.0, -1.0)) == pytest.approx((1.0, 2.0))
    x, y = floor_hit((0.0, 0.0, 2.0), (1.0, 1.0, -1.0))  # type: ignore[misc]
    assert (x, y) == pytest.approx((2.0, 2.0))
    assert floor_hit((0.0, 0.0, 2.0), (0.0, 0.0, 1.0)) is None  # looking up
    assert floor_hit((0.0, 0.0, 2.0), (1.0, 0.0, 0.0)) is None  # parallel
    assert floor_hit((math.nan, 0.0, 2.0), (0.0, 0.0, -1.0)) is None


def test_scan_points_are_in_the_map_frame_and_skip_missing_returns() -> None:
    scan = LidarScan(
        t=1.0,
        ranges_m=np.array([1.0, 0.0, math.nan, 2.0]),
        thetas_rad=np.array([0.0, 1.0, 2.0, math.pi / 2]),
        times_s=np.zeros(4),
        intensities=np.zeros(4),
    )
    pose = Pose2D(1.0, 2.0, math.pi / 2, 1.0)
    pts = scan_points(scan, pose, z_m=0.1)
    assert pts.shape == (2, 3)
    assert pts[0] == pytest.approx([1.0, 3.0, 0.1], abs=1e-6)  # 1 m ahead = +y
    assert pts[1] == pytest.approx([-1.0, 2.0, 0.1], abs=1e-6)  # 2 m to the left = -x


def test_polyline_segments_join_points_and_thin_long_traces() -> None:
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    seg = polyline_segments(xy, 0.5)
    assert seg.shape == (2, 2, 3)
    assert seg[1, 0] == pytest.approx([1.0, 0.0, 0.5])
    assert seg[1, 1] == pytest.approx([1.0, 1.0, 0.5])
    assert polyline_segments(xy[:1], 0.0).shape == (0, 2, 3)
    long = np.stack([np.arange(1000.0), np.zeros(1000)], axis=1)
    thin = polyline_segments(long, 0.0, max_segments=50)
    assert len(thin) <= 50
    assert thin[0, 0, 0] == 0.0 and thin[-1, 1, 0] == 999.0  # ends kept


def test_wall_points_stack_occupied_cell_centres_up_to_the_wall_height() -> None:
    cells = np.zeros((3, 4), dtype=np.int8)
    cells[2, 1] = 127  # row 2 = third from the bottom, column 1
    cells[0, 0] = 10  # below the wall threshold
    pts = wall_points(cells, -1.0, 2.0, 0.05, threshold=30, height_m=0.15)
    assert pts.shape == (3, 3)  # one cell, three layers of 5 cm
    assert pts[:, 0] == pytest.approx(-1.0 + 1.5 * 0.05)
    assert pts[:, 1] == pytest.approx(2.0 + 2.5 * 0.05)
    assert sorted(pts[:, 2]) == pytest.approx([0.025, 0.075, 0.125])


def test_yaw_wxyz_rotates_about_z() -> None:
    w, x, y, z = yaw_wxyz(math.pi / 2)
    assert (x, y) == (0.0, 0.0)
    assert w == pytest.approx(math.sqrt(0.5)) and z == pytest.approx(math.sqrt(0.5))


# -- a real viser server ------------------------------------------------------------------------


async def _click(
    url: str,
    ray_origin: tuple[float, float, float],
    seconds: float,
    done: Callable[[list[str]], bool] = lambda _seen: False,
    **connect: Any,
) -> list[str]:
    """Connect as a viser client, collect scene messages, send one floor click once the map is
    drawn; return as soon as `done(seen)` holds after the click, or after `seconds`."""
    seen: list[str] = []
    async with viser_client(url, **connect) as ws:
        deadline = time.monotonic() + seconds
        clicked = False
        while time.monotonic() < deadline and not (clicked and done(seen)):
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=0.05)
            except TimeoutError:
                raw = None
            if isinstance(raw, bytes):
                seen += [f"{m['type']}:{m.get('name', '')}" for m in viser_messages(raw)]
            if not clicked and any(s.startswith("ImageMessage:/map") for s in seen):
                click = floor_click_message(ray_origin, (0.0, 0.0, -1.0))
                await ws.send(msgspec.msgpack.encode(click))
                clicked = True
    return seen


def _wait(condition: Callable[[], object], timeout_s: float = 5.0) -> None:
    """Poll `condition` until it holds (the assertions after it say what was expected)."""
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.02)


def _grid_state() -> GroundState:
    state = GroundState()
    cells = np.zeros((80, 100), dtype=np.int8)
    cells[:, :5] = 127
    grid = OccupancyGrid(cells, -1.0, -1.0, 0.05, 0.0)
    with state.lock:
        state.set_map(grid)
        state.set_pose("odometry", Pose2D(0.5, 0.5, 0.3, 0.0))
    return state


def test_viser_view_serves_its_client_publishes_the_map_and_a_floor_click_sets_a_goal() -> None:
    state = _grid_state()
    goals: list[tuple[float, float, float | None]] = []
    got = threading.Event()

    def set_goal(x: float, y: float, theta: float | None) -> None:
        goals.append((x, y, theta))
        got.set()

    viz = Viz3D(state, set_goal, port=0, rate_hz=20.0)
    viz.start()
    try:
        with urllib.request.urlopen(viz.url, timeout=10) as resp:
            body = resp.read().decode()
        assert resp.status == 200 and "<html" in body.lower()
        seen = asyncio.run(
            _click(
                viz.url,
                (1.25, 0.75, 4.0),
                seconds=10.0,
                done=lambda seen: got.is_set() and "FrameMessage:/robot" in seen,
            )
        )
        assert got.wait(5.0), f"no goal; scene messages seen: {sorted(set(seen))[:20]}"
        assert goals[0] == (pytest.approx(1.25), pytest.approx(0.75), None)
        assert "FrameMessage:/robot" in seen
    finally:
        viz.stop()


def test_a_refused_goal_does_not_break_the_view() -> None:
    state = _grid_state()
    calls: list[float] = []

    def refuse(x: float, y: float, theta: float | None) -> None:
        calls.append(x)
        raise ValueError("goal outside the map")

    viz = Viz3D(state, refuse, port=0, rate_hz=20.0)
    viz.start()
    try:
        asyncio.run(_click(viz.url, (50.0, 50.0, 4.0), seconds=10.0, done=lambda _: bool(calls)))
        _wait(lambda: calls)
        assert calls == [50.0]
        passes = viz.passes
        _wait(lambda: viz.passes > passes)
        assert viz.passes > passes  # the refresh thread lives on
    finally:
        viz.stop()


def test_refresh_pushes_map_scan_and_traces_and_follows_a_full_trajectory() -> None:
    from unittest import mock

    state = GroundState(trajectory_max_points=50, trajectory_min_step_m=0.0)
    with state.lock:
        state.set_map(OccupancyGrid(np.zeros((10, 20), np.int8), -1.0, -2.0, 0.1, 0.0))
        for i in range(60):  # more than the deque holds: its length stops changing
            state.set_pose("odometry", Pose2D(0.1 * i, 0.0, 0.0, float(i)))
        th = np.array([0.0, math.pi / 2])
        state.scan = LidarScan(1.0, np.array([1.0, 2.0]), th, np.zeros(2), np.zeros(2))
        state.scan_pose = Pose2D(0.0, 0.0, 0.0, 1.0)
    viz = Viz3D(state, lambda *_: None, port=0, rate_hz=5.0)
    viz._server = mock.MagicMock()
    viz._robot = mock.MagicMock()
    scene = viz._server.scene

    viz.refresh()
    image = scene.add_image.call_args
    assert image.args[0] == "/map" and image.args[1].shape == (10, 20, 3)
    assert image.args[2:4] == (pytest.approx(2.0), pytest.approx(1.0))  # width, height m
    assert image.kwargs["position"] == (pytest.approx(0.0), pytest.approx(-1.5), 0.0)
    cloud = scene.add_point_cloud.call_args.args[1]
    assert cloud[:, :2] == pytest.approx(np.array([[1.0, 0.0], [0.0, 2.0]]), abs=1e-6)
    trace = {c.args[0]: c.args[1] for c in scene.add_line_segments.call_args_list}
    assert trace["/trajectory/odometry"][-1, 1, 0] == pytest.approx(5.9)

    with state.lock:
        state.set_pose("odometry", Pose2D(7.0, 0.0, 0.0, 61.0))
    for _ in range(5):  # the traces are redrawn about once a second
        viz.refresh()
    trace = {c.args[0]: c.args[1] for c in scene.add_line_segments.call_args_list}
    assert trace["/trajectory/odometry"][-1, 1, 0] == pytest.approx(7.0)
    assert scene.add_image.call_count == 1  # the unchanged map is not sent again


def test_a_corrected_slam_trace_is_redrawn_though_its_length_and_end_stay() -> None:
    from unittest import mock

    state = GroundState(trajectory_min_step_m=0.0)
    for i in range(20):
        state.set_pose("slam", Pose2D(0.1 * i, 0.0, 0.0, float(i)))
    viz = Viz3D(state, lambda *_: None, port=0, rate_hz=5.0)
    viz._server = mock.MagicMock()
    viz._robot = mock.MagicMock()
    scene = viz._server.scene
    viz.refresh()
    # a loop closure moved the start 0.2 m to the left; the current pose was right already
    end = state.trajectory("slam")[-1]
    state.correct_trajectory("slam", np.array([(0.0, 0.0, 0.2, 0.0), end]))
    assert len(state.trajectory("slam")) == 20 and state.trajectory("slam")[-1] == end
    for _ in range(5):  # the traces are redrawn about once a second
        viz.refresh()
    segments = scene.add_line_segments.call_args_list
    drawn = [c.args[1] for c in segments if c.args[0] == "/trajectory/slam"]
    assert len(drawn) == 2 and drawn[-1][0, 0, 1] == pytest.approx(0.2)


def test_nothing_is_drawn_while_no_client_watches_and_a_client_gets_every_layer() -> None:
    state = _grid_state()
    viz = Viz3D(state, lambda *_: None, port=0, rate_hz=50.0)
    viz.start()
    try:
        _wait(lambda: viz.passes >= 5)
        assert viz.passes >= 5 and viz.refreshes == 0  # the thread runs, draws nothing
        layers = {"ImageMessage:/map", "FrameMessage:/robot"}
        seen = asyncio.run(
            _click(viz.url, (50.0, 50.0, 4.0), seconds=10.0, done=lambda seen: layers <= set(seen))
        )
        assert viz.refreshes > 0
        assert layers <= set(seen)
    finally:
        viz.stop()


def test_a_bad_refresh_rate_is_refused_with_a_clear_error() -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        Viz3D(GroundState(), lambda *_: None, rate_hz=0.0)


async def _press(url: str, label: str, done: Callable[[], object], seconds: float = 10.0) -> bool:
    """Join as a viser client, find the GUI button `label`, press it and stay until `done()`
    holds (or `seconds` have passed); False if the button was not found."""
    async with viser_client(url) as ws:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=0.2)
            except TimeoutError:
                continue
            if not isinstance(raw, bytes):
                continue
            for m in viser_messages(raw):
                if m["type"] == "GuiButtonMessage" and m["props"]["label"] == label:
                    press = {
                        "type": "GuiUpdateMessage",
                        "uuid": m["uuid"],
                        "updates": {"value": True},
                    }
                    await ws.send(msgspec.msgpack.encode(press))
                    while not done() and time.monotonic() < deadline:
                        await asyncio.sleep(0.02)
                    return True
    return False


def test_the_panel_stop_and_clear_goal_buttons_call_their_actions() -> None:
    calls: list[str] = []
    viz = Viz3D(
        _grid_state(),
        lambda *_: None,
        port=0,
        stop=lambda: calls.append("stop"),
        cancel_goal=lambda: calls.append("cancel_goal"),
    )
    viz.start()
    try:
        assert asyncio.run(_press(viz.url, "STOP", lambda: calls))
        assert asyncio.run(_press(viz.url, "Clear goal", lambda: len(calls) >= 2))
        _wait(lambda: len(calls) >= 2)
        assert calls == ["stop", "cancel_goal"]
    finally:
        viz.stop()


def test_the_3d_view_port_is_gated_like_the_dashboard() -> None:
    """viser checks nothing itself: a foreign Host or Origin is refused on its port, a client
    without the token watches but its clicks set no goal, the dashboard's cookie lets it drive."""
    token = "viz-token-0123456789"
    access = AccessPolicy.build(token=token, bind_host="127.0.0.1", port=8000)
    goals: list[float] = []
    viz = Viz3D(_grid_state(), lambda x, *_: goals.append(x), port=0, rate_hz=20.0, access=access)
    viz.start()
    try:
        rebound = urllib.request.Request(viz.url + "/", headers={"Host": "evil.example"})
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(rebound, timeout=10)
        assert refused.value.code == 403
        refused.value.close()  # its open response would hold viser's stop() up for 5 s
        with pytest.raises(websockets.InvalidStatus) as foreign:
            asyncio.run(_click(viz.url, (1.0, 0.5, 4.0), 1.0, origin="http://evil.example"))
        assert foreign.value.response.status_code == 403

        # each click is handled (a goal, or a refusal counted) and its client told so
        def told(_seen: list[str]) -> bool:
            return any(m.startswith("NotificationShowMessage") for m in _seen)

        asyncio.run(_click(viz.url, (1.0, 0.5, 4.0), 10.0, told))
        assert goals == [] and viz.refused == 1  # no token: watch only
        cookie = {"Cookie": f"{cookie_name(8000)}={token}"}
        asyncio.run(_click(viz.url, (1.25, 0.5, 4.0), 10.0, told, additional_headers=cookie))
        assert goals == [pytest.approx(1.25)]
        # a stale cookie (an earlier run's token) counts as none (issue 19.8): watch only
        stale = {"Cookie": f"{cookie_name(8000)}=nope"}
        asyncio.run(_click(viz.url, (1.0, 0.5, 4.0), 10.0, told, additional_headers=stale))
        assert goals == [pytest.approx(1.25)] and viz.refused == 2
        with pytest.raises(websockets.InvalidStatus) as wrong:
            asyncio.run(
                _click(
                    viz.url,
                    (1.0, 0.5, 4.0),
                    1.0,
                    additional_headers={"Authorization": "Bearer nope"},
                )
            )
        assert wrong.value.response.status_code == 401
    finally:
        viz.stop()


def test_follow_robot_is_each_browsers_own() -> None:
    from unittest import mock

    viz = Viz3D(_grid_state(), lambda *_: None, port=0)
    viz._server = mock.MagicMock()
    clients = {}
    for client_id in (1, 2):
        client = mock.MagicMock()
        client.client_id = client_id
        client.camera.position, client.camera.look_at = (0.0, -3.0, 3.0), (0.0, 0.0, 0.0)
        clients[client_id] = client
    viz._server.get_clients.return_value = clients
    boxes = {}
    for client in clients.values():  # each browser gets its own Follow robot box
        viz._build_camera_panel(client)
        boxes[client.client_id] = client.gui.add_checkbox.return_value
    handler = boxes[1].on_update.call_args.args[0]
    boxes[1].value = True
    handler(None)  # browser 1 ticks it
    assert viz.following == {1}
    viz._follow()
    assert clients[1].camera.look_at == (0.5, 0.5, 0.0)  # the robot's pose
    assert clients[2].camera.look_at == (0.0, 0.0, 0.0)  # browser 2's camera stays
    viz._server.gui.add_checkbox.assert_not_called()  # no shared Follow box
    del clients[1]  # browser 1 leaves
    viz._follow()
    assert viz.following == set()
