"""The guidance node over real LCM (own URL, ttl=0): pose + path in, MBOT_VEL_CMD out.

The test pumps the node's bus and calls `tick` itself, so nothing depends on thread timing.
"""

from __future__ import annotations

import argparse
import math
import time
from collections import deque
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from botlab import codec
from botlab.bus import Bus
from botlab.channels import (
    CONTROLLER_PATH,
    GUIDANCE_STATUS,
    LIDAR,
    MBOT_ODOMETRY,
    MBOT_VEL_CMD,
    PATH_REQUEST,
    SLAM_POSE,
)
from botlab.codec import pose_to_lcm, scan_to_lcm
from botlab.messages import Path2D
from botlab.types import LidarScan, Pose2D
from lcmtypes import guidance_status_t, planner_request_t, twist2D_t
from server.guidance import node as guidance_node
from server.guidance.follow import Mode
from server.guidance.node import GuidanceNode


class Harness:
    """A guidance node, a publisher standing in for SLAM / bot / planner, and a listener."""

    def __init__(self, url: str) -> None:
        self.node = GuidanceNode(Bus(url))
        self.tx = Bus(url)
        self.rx = Bus(url)
        self.cmds: list[twist2D_t] = []
        self.statuses: list[guidance_status_t] = []
        self.requests: list[planner_request_t] = []
        self.rx.subscribe(MBOT_VEL_CMD, twist2D_t, self.cmds.append)
        self.rx.subscribe(GUIDANCE_STATUS, guidance_status_t, self.statuses.append)
        self.rx.subscribe(PATH_REQUEST, planner_request_t, self.requests.append)
        self.t_s = 100.0

    def pump(self, channel: str, count: int) -> None:
        """Let the node handle `count` more messages on `channel` (waiting up to 2 s)."""
        stats = self.node.bus.stats[channel]
        want = stats.received + count
        deadline = time.monotonic() + 2.0
        while stats.received < want and time.monotonic() < deadline:
            self.node.bus.handle(0.05)
        assert stats.received >= want, f"node did not receive {channel}"

    def listen(self) -> None:
        """Take in what the node sent, until the bus is quiet for 0.2 s."""
        while self.rx.handle(0.2):
            pass

    def send_pose(self, pose: Pose2D, slam: bool = True) -> None:
        """Odometry (identity frame) and, if `slam`, a SLAM pose, both stamped now."""
        stamped = Pose2D(pose.x, pose.y, pose.theta, self.t_s)
        self.tx.publish(MBOT_ODOMETRY, pose_to_lcm(stamped))
        self.pump(MBOT_ODOMETRY, 1)
        if slam:
            self.tx.publish(SLAM_POSE, pose_to_lcm(stamped))
            self.pump(SLAM_POSE, 1)

    def send_path(self, path: list[Pose2D]) -> None:
        self.tx.publish(CONTROLLER_PATH, codec.PATH.to_lcm(Path2D(tuple(path), self.t_s)))
        self.pump(CONTROLLER_PATH, 1)

    def advance(self, dt_s: float = 0.05, pose: Pose2D | None = None, slam: bool = True) -> None:
        self.t_s += dt_s
        self.send_pose(pose or Pose2D(), slam)
        self.node.tick(time.monotonic())


@pytest.fixture
def harness(lcm_url: str) -> Iterator[Harness]:
    h = Harness(lcm_url)
    yield h
    for bus in (h.node.bus, h.tx, h.rx):
        bus.stop()


def test_path_and_pose_in_velocity_command_out(harness: Harness) -> None:
    harness.send_pose(Pose2D())
    harness.send_path([Pose2D(0.0, 0.0), Pose2D(2.0, 0.0, 0.0)])
    for _ in range(10):
        harness.advance()
    harness.listen()
    assert harness.cmds, "no MBOT_VEL_CMD"
    assert harness.cmds[-1].vx > 0.1
    # stamped on the bot's clock (plus the little wall time since the last stamp)
    assert harness.cmds[-1].utime == pytest.approx(harness.t_s * 1e6, abs=1e6)
    status = harness.statuses[-1]
    assert status.state == guidance_status_t.FOLLOWING
    assert (status.goal.x, status.goal.y) == (2.0, 0.0)
    assert status.distance_to_goal_m == pytest.approx(2.0)


def test_empty_path_sends_zero_twist_then_goes_quiet(harness: Harness) -> None:
    harness.send_pose(Pose2D())
    harness.send_path([Pose2D(0.0, 0.0), Pose2D(2.0, 0.0, 0.0)])
    for _ in range(5):
        harness.advance()
    harness.send_path([])
    harness.listen()
    assert harness.node.state.mode is Mode.IDLE
    assert (harness.cmds[-1].vx, harness.cmds[-1].wz) == (0.0, 0.0)
    for _ in range(guidance_node.STOP_REPEATS + 5):
        harness.advance()
    harness.listen()
    zeros = [c for c in harness.cmds if c.vx == 0.0 and c.wz == 0.0]
    assert len(zeros) == guidance_node.STOP_REPEATS, "a few zero twists, then quiet"


def test_a_silent_slam_is_driven_through_on_odometry_then_stops_the_robot(
    harness: Harness,
) -> None:
    harness.send_pose(Pose2D())
    harness.send_path([Pose2D(0.0, 0.0), Pose2D(2.0, 0.0, 0.0)])
    for _ in range(5):
        harness.advance()
    cfg = harness.node.cfg
    # SLAM goes quiet while the bot's clock and its odometry run on (the robot moving at the
    # carried speed): past the stale timeout the fix carried by odometry is still driven on,
    # slowly
    x = 0.0
    for _ in range(round(cfg.stale_pose_timeout_s / 0.05) + 3):
        x += cfg.carry_speed_m_s * 0.05
        harness.advance(pose=Pose2D(x, 0.0, 0.0), slam=False)
    harness.listen()
    assert harness.node.state.mode is Mode.FOLLOWING
    assert 0.0 < harness.cmds[-1].vx <= cfg.carry_speed_m_s + 1e-6
    assert "on odometry" in harness.statuses[-1].message
    # ... until the fix is carry_max_s old
    for i in range(round((cfg.carry_max_s - cfg.stale_pose_timeout_s) / 0.05) + 3):
        x += cfg.carry_speed_m_s * 0.05
        harness.advance(pose=Pose2D(x, 0.0, 0.0), slam=False)
        if i % 10 == 9:
            harness.listen()  # as it goes: a long backlog would overflow the socket's buffer
    harness.listen()
    assert harness.node.state.mode is Mode.WAITING_POSE
    assert (harness.cmds[-1].vx, harness.cmds[-1].wz) == (0.0, 0.0)
    assert harness.statuses[-1].state == guidance_status_t.WAITING_POSE
    harness.advance(pose=Pose2D(x, 0.0, 0.0))
    assert harness.node.state.mode is Mode.FOLLOWING


def test_straying_sends_a_path_request_for_the_same_goal(harness: Harness) -> None:
    harness.send_pose(Pose2D(0.0, 0.5, 0.0))
    harness.send_path([Pose2D(0.0, 0.0), Pose2D(2.0, 0.0, 0.3)])
    harness.advance(pose=Pose2D(0.0, 0.5, 0.0))
    harness.listen()
    assert len(harness.requests) == 1
    goal = harness.requests[0].goal
    assert (goal.x, goal.y) == (2.0, 0.0)
    assert goal.theta == pytest.approx(0.3)
    assert harness.requests[0].require_plan
    assert harness.statuses[-1].replan_requests == 1


def test_odometry_carries_the_pose_between_slam_fixes(harness: Harness) -> None:
    harness.send_pose(Pose2D(1.0, 1.0, math.pi / 2))
    harness.t_s += 0.1
    # the wheels say the robot went 0.2 m forward since the SLAM fix
    harness.send_pose(Pose2D(1.0, 1.2, math.pi / 2), slam=False)
    pose = harness.node.current_pose()
    assert pose is not None
    assert (pose.x, pose.y) == pytest.approx((1.0, 1.2), abs=1e-6)
    assert pose.t == pytest.approx(harness.t_s - 0.1)


def test_malformed_bytes_are_dropped_and_counted(harness: Harness) -> None:
    harness.send_pose(Pose2D())
    for channel in (CONTROLLER_PATH, SLAM_POSE):
        harness.tx.publish_bytes(channel, b"\x00\x01garbage")
        harness.pump(channel, 1)
        assert harness.node.bus.stats[channel].decode_errors == 1
    bad = pose_to_lcm(Pose2D(math.nan, 0.0, 0.0, harness.t_s))
    harness.tx.publish(SLAM_POSE, bad)
    harness.pump(SLAM_POSE, 1)
    assert harness.node.bus.stats[SLAM_POSE].handler_errors == 1
    harness.send_path([Pose2D(0.0, 0.0), Pose2D(1.0, 0.0)])
    harness.advance()
    assert harness.node.state.mode is Mode.FOLLOWING


def test_command_line_settings() -> None:
    parser = argparse.ArgumentParser()
    guidance_node.configure(parser)
    args = parser.parse_args(["--max-speed", "0.2", "--goal-heading-tolerance-deg", "2"])
    cfg = guidance_node.config_from_args(args)
    assert cfg.max_speed_m_s == 0.2
    assert cfg.goal_heading_tolerance_rad == pytest.approx(math.radians(2.0))
    bad = parser.parse_args(["--max-speed", "-1"])
    assert guidance_node.run(bad) == 2


def announce_a_path(harness: Harness) -> None:
    """The robot at the origin; PLANNER_STATUS announces a 4-waypoint path to (3, 1)."""
    from botlab.channels import PLANNER_STATUS
    from lcmtypes import planner_status_t

    harness.send_pose(Pose2D())
    status = planner_status_t()
    status.utime = round(harness.t_s * 1e6)
    status.result = planner_status_t.PLANNED
    status.goal = pose_to_lcm(Pose2D(3.0, 1.0, 0.5, harness.t_s))
    status.num_waypoints = 4
    status.message = ""
    harness.tx.publish(PLANNER_STATUS, status)
    harness.pump(PLANNER_STATUS, 1)


def test_announced_path_that_never_arrives_is_asked_for_again(harness: Harness) -> None:
    announce_a_path(harness)  # ... but its CONTROLLER_PATH is lost
    for _ in range(round(guidance_node.LOST_PATH_S / 0.05) + 2):
        harness.advance()
    harness.listen()
    assert len(harness.requests) == 1
    assert (harness.requests[0].goal.x, harness.requests[0].goal.y) == (3.0, 1.0)
    # once the path arrives, no more requests
    harness.send_path([Pose2D(0.0, 0.0), Pose2D(3.0, 1.0, 0.5)])
    for _ in range(round(3 * guidance_node.LOST_PATH_S / 0.05)):
        harness.advance()
    harness.listen()
    assert len(harness.requests) == 1


def test_an_announced_path_is_not_asked_for_after_a_cancel(harness: Harness) -> None:
    """The planner announced a path, then the path was cancelled (an empty CONTROLLER_PATH,
    as a mission's cancel sends): the cancelled goal is never asked for again."""
    announce_a_path(harness)
    harness.send_path([])  # cancelled before the announced path came
    for _ in range(round(3 * guidance_node.LOST_PATH_S / 0.05)):
        harness.advance()
    harness.listen()
    assert harness.requests == []


def _follow_for(harness: Harness, ticks: int) -> None:
    harness.send_pose(Pose2D())
    harness.send_path([Pose2D(0.0, 0.0), Pose2D(2.0, 0.0, 0.0)])
    for _ in range(ticks):
        harness.advance()


def test_a_bot_restart_does_not_stall_guidance(harness: Harness) -> None:
    _follow_for(harness, 5)
    harness.t_s = 0.5  # the bot restarted: its clock counts from zero again
    for _ in range(harness.node.clock.confirm_count + 5):
        harness.advance()
    harness.listen()
    assert harness.node.clock.restarts == 1
    assert harness.node.state.mode is Mode.FOLLOWING
    assert harness.cmds[-1].vx > 0.0
    assert harness.cmds[-1].utime == pytest.approx(harness.t_s * 1e6, abs=1e6), "its new clock"


def test_one_odometry_stamp_in_the_year_2100_is_dropped(harness: Harness) -> None:
    _follow_for(harness, 5)
    stamp = Pose2D(0.0, 0.0, 0.0, 4.1e9)
    harness.tx.publish(MBOT_ODOMETRY, pose_to_lcm(stamp))
    harness.pump(MBOT_ODOMETRY, 1)
    for _ in range(round(2 * harness.node.cfg.stale_pose_timeout_s / 0.05)):
        harness.advance()
    assert harness.node.clock.dropped == 1
    assert harness.node.state.mode is Mode.FOLLOWING, "not left waiting for a pose"


def test_a_slam_pose_jump_stops_asks_for_a_path_and_follows_the_new_one(
    harness: Harness,
) -> None:
    _follow_for(harness, 10)
    harness.listen()
    assert harness.cmds[-1].vx > 0.1 and not harness.requests
    # a loop closure: SLAM now puts the robot 0.6 m to the left of where odometry carried it
    harness.advance(pose=Pose2D(0.0, 0.0), slam=False)
    harness.t_s += 0.05
    harness.tx.publish(SLAM_POSE, pose_to_lcm(Pose2D(0.0, 0.6, 0.0, harness.t_s)))
    harness.pump(SLAM_POSE, 1)
    for _ in range(10):
        harness.advance(slam=False)
    harness.listen()
    assert harness.node.counters.pose_jumps == 1
    assert len(harness.requests) == 1 and harness.requests[0].goal.x == 2.0
    assert (harness.cmds[-1].vx, harness.cmds[-1].wz) == (0.0, 0.0), "stopped"
    harness.send_path([Pose2D(0.0, 0.6), Pose2D(2.0, 0.0, 0.0)])
    for _ in range(10):
        harness.advance(slam=False)
    harness.listen()
    assert harness.node.state.mode is Mode.FOLLOWING
    assert harness.cmds[-1].vx > 0.0


def test_a_wall_on_the_lidar_stops_the_robot_the_path_does_not_know(harness: Harness) -> None:
    _follow_for(harness, 10)
    thetas = np.linspace(-0.6, 0.6, 61)
    scan = LidarScan(
        t=harness.t_s,
        ranges_m=0.08 / np.cos(thetas),  # a wall 8 cm ahead of the centre
        thetas_rad=thetas,
        times_s=np.full(61, harness.t_s),
    )
    harness.tx.publish(LIDAR, scan_to_lcm(scan))
    harness.pump(LIDAR, 1)
    points = harness.node.obstacles()
    assert points is not None and points[30] == pytest.approx((0.08, 0.0))
    for _ in range(3):
        harness.advance()
    harness.listen()
    assert harness.cmds[-1].vx == 0.0
    assert "blocked" in harness.statuses[-1].message
    assert harness.requests, "asks for a path around it"


class QueueBus:
    """A bus whose messages wait in a queue until handled: a backlog, deterministically."""

    def __init__(self) -> None:
        self.handlers: dict[str, Callable[[Any], None]] = {}
        self.queue: deque[tuple[str, Any]] = deque()
        self.sent: list[tuple[str, Any]] = []

    def subscribe(self, channel: str, decoder: Any, handler: Callable[[Any], None]) -> None:
        self.handlers[channel] = handler

    def handle(self, timeout_s: float) -> bool:
        if not self.queue:
            return False
        channel, value = self.queue.popleft()
        self.handlers[channel](value)
        return True

    def send(self, channel: str, codec: Any, value: Any) -> None:
        self.sent.append((channel, value))


def test_after_a_backlog_it_steers_on_the_newest_pose() -> None:
    # the process was held up (a busy machine) while 2 s of poses piled up: the next command
    # is for the newest one, not one of a string computed for the backlog
    bus = QueueBus()
    node = GuidanceNode(bus)  # type: ignore[arg-type]
    node.on_odometry(Pose2D(0.0, 0.0, 0.0, 100.0))
    node.on_slam_pose(Pose2D(0.0, 0.0, 0.0, 100.0))
    node.on_path(Path2D((Pose2D(), Pose2D(2.0, 0.0, 0.0)), 100.0))
    bus.sent.clear()
    for i in range(1, 41):
        stamped = Pose2D(0.0075 * i, 0.0, 0.0, 100.0 + 0.05 * i)
        bus.queue.extend([(MBOT_ODOMETRY, stamped), (SLAM_POSE, stamped)])
    node.spin_once()
    assert not bus.queue, "the whole backlog is handled before the tracker steps"
    cmds = [m for channel, m in bus.sent if channel == MBOT_VEL_CMD]
    assert len(cmds) == 1
    assert cmds[0].t == pytest.approx(102.0, abs=0.1)


def test_it_waits_for_messages_until_its_clock_can_make_a_tick_due(harness: Harness) -> None:
    """The bot clock stands still for `hold_s` after a stamp: waking before it could make a
    tick due would find nothing to do (and each wake-up costs CPU on an idle robot)."""
    node = harness.node
    period_s = 1.0 / node.rate_hz
    assert node.wait_s(50.0) == pytest.approx(period_s / 4.0)  # no stamp yet
    node.clock.observe(10.0, 100.0)
    assert node.tick(100.0) is not None
    hold_s = node.clock.hold_s
    assert hold_s > period_s  # so a whole period passes without a tick due
    assert node.wait_s(100.0) == pytest.approx(period_s)
    almost = 100.0 + hold_s + period_s - 0.02
    assert node.wait_s(almost) == pytest.approx(0.02)
    assert node.wait_s(100.0 + hold_s + period_s) == 0.0
    assert node.tick(100.0 + hold_s + period_s) is not None
