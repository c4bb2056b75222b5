"""The planner node over real LCM (own URL, ttl=0): map + pose + request in, path + status out."""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

from botlab import codec
from botlab.bus import Bus
from botlab.channels import CONTROLLER_PATH, PATH_REQUEST, PLANNER_STATUS, SLAM_MAP, SLAM_POSE
from botlab.codec import grid_to_lcm, pose_to_lcm
from botlab.codes import PlanCode
from botlab.messages import PlannerStatus
from botlab.types import OccupancyGrid, Pose2D
from lcmtypes import path2D_t, planner_request_t, planner_status_t
from server.planning import node as planner_node
from server.planning.config import PlannerConfig
from server.planning.node import PlannerNode


def room_grid() -> OccupancyGrid:
    cells = np.full((40, 80), -127, dtype=np.int8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = 127
    cells[8:32, 40] = 127
    return OccupancyGrid(cells, 0.0, 0.0, 0.05, 1.0)


class Harness:
    def __init__(self, url: str) -> None:
        self.node = PlannerNode(Bus(url))
        self.tx = Bus(url)
        self.rx = Bus(url)
        self.paths: list[list[Pose2D]] = []
        self.statuses: list[PlannerStatus] = []
        self.rx.subscribe(
            CONTROLLER_PATH,
            path2D_t,
            lambda m: self.paths.append(list(codec.PATH.from_lcm(m).poses)),
        )
        self.rx.subscribe(
            PLANNER_STATUS,
            planner_status_t,
            lambda m: self.statuses.append(codec.PLANNER_STATUS.from_lcm(m)),
        )

    def pump(self, channel: str, count: int = 1) -> None:
        stats = self.node.bus.stats[channel]
        want = stats.received + count
        deadline = time.monotonic() + 3.0
        while stats.received < want and time.monotonic() < deadline:
            self.node.bus.handle(0.05)
        assert stats.received >= want, f"node did not receive {channel}"

    def listen(self, statuses: int) -> None:
        deadline = time.monotonic() + 3.0
        while len(self.statuses) < statuses and time.monotonic() < deadline:
            self.rx.handle(0.05)
        assert len(self.statuses) >= statuses, "no PLANNER_STATUS"

    def request(self, goal: Pose2D) -> None:
        msg = planner_request_t()
        msg.utime = 0
        msg.goal = pose_to_lcm(goal)
        msg.require_plan = True
        self.tx.publish(PATH_REQUEST, msg)
        self.pump(PATH_REQUEST)

    def close(self) -> None:
        for bus in (self.node.bus, self.tx, self.rx):
            bus.stop()


@pytest.fixture
def harness(lcm_url: str) -> Iterator[Harness]:
    h = Harness(lcm_url)
    yield h
    h.close()


def test_map_pose_request_gives_path_and_status(harness: Harness) -> None:
    harness.tx.publish(SLAM_MAP, grid_to_lcm(room_grid()))
    harness.pump(SLAM_MAP)
    harness.tx.publish(SLAM_POSE, pose_to_lcm(Pose2D(0.5, 1.0, 0.0, 2.0)))
    harness.pump(SLAM_POSE)
    harness.request(Pose2D(3.5, 1.0, math.pi / 2))
    harness.listen(1)
    status = harness.statuses[-1]
    assert status.result == PlanCode.PLANNED
    assert status.plan_time_ms > 0 and status.num_waypoints >= 3
    path = harness.paths[-1]
    assert len(path) == status.num_waypoints
    assert math.isclose(path[0].x, 0.5, abs_tol=1e-6) and math.isclose(
        path[-1].x, 3.5, abs_tol=1e-6
    )
    assert math.isclose(path[-1].theta, math.pi / 2, abs_tol=1e-6)


def test_goal_outside_map_and_malformed_bytes(harness: Harness) -> None:
    harness.tx.publish(SLAM_MAP, grid_to_lcm(room_grid()))
    harness.pump(SLAM_MAP)
    harness.tx.publish(SLAM_POSE, pose_to_lcm(Pose2D(0.5, 1.0, 0.0, 2.0)))
    harness.pump(SLAM_POSE)
    harness.tx.publish_bytes(PATH_REQUEST, b"\x00garbage")
    harness.tx.publish_bytes(SLAM_MAP, b"\x01\x02")
    harness.pump(PATH_REQUEST)
    harness.pump(SLAM_MAP)
    assert harness.node.bus.stats[PATH_REQUEST].decode_errors == 1
    assert harness.node.bus.stats[SLAM_MAP].decode_errors == 1
    harness.request(Pose2D(-56.0, 1.0))
    harness.listen(1)
    assert harness.statuses[-1].result == PlanCode.GOAL_OUTSIDE_MAP
    assert "56.0 m beyond the known map" in harness.statuses[-1].message
    assert "max_goal_beyond_m" in harness.statuses[-1].message
    assert harness.paths[-1] == []


def test_request_before_map_is_no_map(harness: Harness) -> None:
    harness.request(Pose2D(1.0, 1.0))
    harness.listen(1)
    assert harness.statuses[-1].result == PlanCode.NO_MAP


def test_cli_options() -> None:
    parser = argparse.ArgumentParser()
    planner_node.configure(parser)
    args = parser.parse_args(["--lcm-url", "udpm://239.255.76.67:7667?ttl=0", "--unknown-blocked"])
    assert args.unknown_blocked and args.planner == "astar"


def test_warm_up_plans_around_the_wall() -> None:
    lengths = planner_node.warm_up(PlannerConfig())
    assert len(lengths) == 2
    assert all(length > 0.5 for length in lengths)  # around the wall, not through (0.4 m)


def test_nan_pose_dropped_and_counted(harness: Harness) -> None:
    harness.tx.publish(SLAM_POSE, pose_to_lcm(Pose2D(math.nan, 1.0, 0.0, 2.0)))
    harness.pump(SLAM_POSE)
    assert harness.node.bus.stats[SLAM_POSE].handler_errors == 1


def test_stamps_off_the_bots_clock_are_dropped_and_a_restart_followed(harness: Harness) -> None:
    harness.tx.publish(SLAM_MAP, grid_to_lcm(replace(room_grid(), t=100.0)))
    harness.pump(SLAM_MAP)
    for t_s in (100.0, 4.1e9, 100.1):  # one pose stamped in the year 2100, far from the spot
        x = 3.0 if t_s > 1e9 else 0.5
        harness.tx.publish(SLAM_POSE, pose_to_lcm(Pose2D(x, 1.0, 0.0, t_s)))
        harness.pump(SLAM_POSE)
    assert harness.node.clock.dropped == 1
    harness.request(Pose2D(3.5, 1.0))
    harness.listen(1)
    assert harness.statuses[-1].t == pytest.approx(100.1)
    assert harness.paths[-1][0].x == pytest.approx(0.5), "planned from the real pose"
    for t_s in (0.1, 0.2, 0.3, 0.4):  # the bot restarted: its clock counts from zero
        harness.tx.publish(SLAM_POSE, pose_to_lcm(Pose2D(0.6, 1.0, 0.0, t_s)))
        harness.pump(SLAM_POSE)
    harness.request(Pose2D(3.5, 1.0))
    harness.listen(2)
    assert harness.node.clock.restarts == 1
    assert harness.statuses[-1].t == pytest.approx(0.4), "stamped on its new clock"
    assert all(p.t == pytest.approx(0.4) for p in harness.paths[-1])
