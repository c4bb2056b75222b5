"""The explorer node over real LCM (own URL, ttl=0)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from botlab import codec
from botlab.bus import Bus
from botlab.channels import (
    CONTROLLER_PATH,
    EXPLORATION_CMD,
    EXPLORATION_STATUS,
    PATH_REQUEST,
    SLAM_MAP,
    SLAM_MAP_TILES,
    SLAM_POSE,
)
from botlab.codec import grid_to_lcm, pose_to_lcm
from botlab.messages import MapTiles
from botlab.types import OccupancyGrid, Pose2D
from lcmtypes import exploration_cmd_t, exploration_status_t, path2D_t, planner_request_t
from server.exploration.node import ExplorerNode


def pump(bus: Bus, channel: str, count: int) -> None:
    stats = bus.stats[channel]
    want = stats.received + count
    deadline = time.monotonic() + 2.0
    while stats.received < want and time.monotonic() < deadline:
        bus.handle(0.05)
    assert stats.received >= want, f"nothing on {channel}"


def wait_for(bus: Bus, done: Callable[[], bool]) -> None:
    deadline = time.monotonic() + 2.0
    while not done() and time.monotonic() < deadline:
        bus.handle(0.05)


def test_start_map_pose_gives_frontier_request_and_status(lcm_url: str) -> None:
    node = ExplorerNode(Bus(lcm_url))
    tx, rx = Bus(lcm_url), Bus(lcm_url)
    requests: list[planner_request_t] = []
    statuses: list[exploration_status_t] = []
    paths: list[path2D_t] = []
    rx.subscribe(PATH_REQUEST, planner_request_t, requests.append)
    rx.subscribe(EXPLORATION_STATUS, exploration_status_t, statuses.append)
    rx.subscribe(CONTROLLER_PATH, path2D_t, paths.append)
    try:
        cells = np.full((40, 80), -127, dtype=np.int8)
        cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = 127
        cells[1:-1, 50:79] = 0
        tx.publish(SLAM_POSE, pose_to_lcm(Pose2D(0.5, 0.5, 0.0, 10.0)))
        tx.publish(SLAM_MAP, grid_to_lcm(OccupancyGrid(cells, 0.0, 0.0, 0.05, 10.0)))
        pump(node.bus, SLAM_MAP, 1)
        tx.publish_bytes(EXPLORATION_CMD, b"junk")
        pump(node.bus, EXPLORATION_CMD, 1)
        assert node.bus.stats[EXPLORATION_CMD].decode_errors == 1
        cmd = exploration_cmd_t()
        cmd.command, cmd.return_home = exploration_cmd_t.START, True
        tx.publish(EXPLORATION_CMD, cmd)
        pump(node.bus, EXPLORATION_CMD, 1)
        node.tick(time.monotonic(), force=True)
        wait_for(rx, lambda: bool(requests and statuses))
        assert requests, "no PATH_REQUEST for a frontier"
        assert 2.3 < requests[-1].goal.x < 2.6
        assert statuses[-1].state == exploration_status_t.STATE_EXPLORING_MAP
        assert statuses[-1].status == exploration_status_t.STATUS_IN_PROGRESS
        cmd.command = exploration_cmd_t.STOP
        tx.publish(EXPLORATION_CMD, cmd)
        pump(node.bus, EXPLORATION_CMD, 1)
        asked = len(requests)
        wait_for(rx, lambda: bool(paths) and len(requests) > asked)
        assert paths and paths[-1].path_length == 0, "STOP sends an empty path"
        # ... and cancels the planner's goal (a later replan would set the robot going again)
        assert len(requests) == asked + 1 and math.isnan(requests[-1].goal.x)
    finally:
        for bus in (node.bus, tx, rx):
            bus.stop()


def test_a_frontier_at_the_edge_of_the_known_tiles_is_explored(lcm_url: str) -> None:
    """Free space reaching the edge of SLAM's tiles borders unknown space beyond them (a whole
    grid of that extent alone would have no frontier there)."""
    node = ExplorerNode(Bus(lcm_url))
    tx, rx = Bus(lcm_url), Bus(lcm_url)
    requests: list[planner_request_t] = []
    rx.subscribe(PATH_REQUEST, planner_request_t, requests.append)
    try:
        side = 32
        cells = np.full((side, 2 * side), -127, dtype=np.int8)
        cells[0, :] = cells[-1, :] = cells[:, 0] = 127  # open to the east, at the tiles' edge
        tiles = MapTiles(
            generation=1,
            cleared=True,
            tile_count=2,
            origin_x_m=0.0,
            origin_y_m=0.0,
            cell_size_m=0.05,
            tile_x=np.array([0, 1], dtype=np.int32),
            tile_y=np.array([0, 0], dtype=np.int32),
            cells=np.stack([cells[:, :side], cells[:, side:]]),
            t=10.0,
        )
        tx.publish(SLAM_POSE, pose_to_lcm(Pose2D(0.5, 0.8, 0.0, 10.0)))
        tx.publish_bytes(SLAM_MAP_TILES, codec.MAP_TILES.encode(tiles))
        pump(node.bus, SLAM_MAP_TILES, 1)
        cmd = exploration_cmd_t()
        cmd.command, cmd.return_home = exploration_cmd_t.START, False
        tx.publish(EXPLORATION_CMD, cmd)
        pump(node.bus, EXPLORATION_CMD, 1)
        node.tick(time.monotonic(), force=True)
        wait_for(rx, lambda: bool(requests))
        assert requests, "no PATH_REQUEST for the frontier at the tiles' edge"
        assert requests[-1].goal.x > 2.5  # the east end, 3.2 m
    finally:
        for bus in (node.bus, tx, rx):
            bus.stop()


def test_stamps_off_the_bots_clock_are_dropped_and_a_restart_followed(lcm_url: str) -> None:
    node = ExplorerNode(Bus(lcm_url))
    try:
        wall = time.monotonic()
        node.on_pose(Pose2D(0.5, 0.5, 0.0, 100.0))
        node.on_pose(Pose2D(3.0, 3.0, 0.0, 4.1e9))  # the year 2100
        assert node.clock.dropped == 1
        assert node._pose is not None and node._pose.x == 0.5
        before = node.clock.now(wall)
        for t_s in (0.1, 0.2, 0.3):  # the bot restarted
            node.on_pose(Pose2D(0.6, 0.5, 0.0, t_s))
        assert node.clock.restarts == 1 and node._pose.x == 0.6
        now = node.clock.now(time.monotonic())
        assert before is not None and now is not None and now >= before, "its timers run on"
    finally:
        node.bus.stop()
