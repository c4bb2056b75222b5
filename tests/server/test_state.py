"""The server's state and fan-out without sockets: trajectories, map versions, map renders."""

from __future__ import annotations

import numpy as np

from botlab.types import OccupancyGrid, Pose2D
from server.core.config import Settings
from server.feed.broadcast import Broadcast
from server.feed.hub import Hub
from server.feed.outbox import MapUpdate
from server.station.state import GroundState, changed_rect
from server.wire.protocol import Rect, parse_map_frame


def test_trajectory_is_decimated_and_bounded() -> None:
    step = 1 / 64  # exact in binary
    state = GroundState(
        trajectory_max_points=5, trajectory_min_step_m=8 * step, trajectory_max_gap_s=100
    )
    for i in range(100):  # one pose in eight has moved far enough
        state.set_pose("odometry", Pose2D(step * i, 0.0, 0.0, 0.01 * i))
    points = state.trajectory("odometry")
    assert [p[1] for p in points] == [1.0, 1.125, 1.25, 1.375, 1.5]  # the last five kept
    state.set_pose("odometry", Pose2D(1.5, 0.0, 1.0, 1.0))  # a turn on the spot is kept
    assert state.trajectory("odometry")[-1][3] == 1.0


def test_changed_rect_and_map_versions() -> None:
    a = np.zeros((10, 12), np.int8)
    b = a.copy()
    assert changed_rect(a, b) is None
    b[2, 3] = 5
    b[7, 1] = -5
    assert changed_rect(a, b) == Rect(1, 2, 3, 6)
    state = GroundState()
    first = state.set_map(OccupancyGrid(a, 0, 0, 0.1, 1.0))
    assert (first.version, first.changed) == (1, None)
    same = state.set_map(OccupancyGrid(a.copy(), 0, 0, 0.1, 2.0))
    assert same.version == 1  # nothing changed: no new version
    second = state.set_map(OccupancyGrid(b, 0, 0, 0.1, 3.0))
    assert (second.version, second.changed) == (2, Rect(1, 2, 3, 6))
    moved = state.set_map(OccupancyGrid(b, 1.0, 0, 0.1, 4.0))
    assert (moved.version, moved.changed) == (3, None)
    assert (first.generation, second.generation, moved.generation) == (1, 1, 2)


def test_a_joiner_gets_the_map_rendered_from_the_current_grid() -> None:
    state = GroundState()
    hub = Hub(state)
    broadcast = Broadcast(state, hub, Settings(nodes=[], viser_enabled=False), {})
    cells = np.arange(20, dtype=np.int8).reshape(4, 5)
    state.set_map(OccupancyGrid(cells, -1.0, 2.0, 0.5, 1.0))
    box = broadcast.connect()
    frames = []
    while (frame := box.pop()) is not None:
        frames.append(frame)
    (update,) = [f for f in frames if isinstance(f, MapUpdate)]
    header, data = parse_map_frame(hub.render(update) or b"")
    assert header["full"] and header["tiles"] == [{"x0": 0, "y0": 0, "w": 5, "h": 4}]
    assert header["generation"] == 1 and header["origin_x_m"] == -1.0
    np.testing.assert_array_equal(np.frombuffer(data, np.int8).reshape(4, 5), cells)
    rect = hub.render(MapUpdate("map", False, Rect(1, 1, 2, 2)))
    header, data = parse_map_frame(rect or b"")
    assert not header["full"] and header["tiles"] == [{"x0": 1, "y0": 1, "w": 2, "h": 2}]
    np.testing.assert_array_equal(np.frombuffer(data, np.int8).reshape(2, 2), cells[1:3, 1:3])
    assert hub.render(MapUpdate("cspace", True)) is None  # no overlay yet
