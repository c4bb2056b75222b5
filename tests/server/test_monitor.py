"""The monitor: what the bus reports becomes alerts (diagnostics, collisions, stalls, refused
goals, stale poses, dropped messages), on a stepped clock, without LCM."""

from __future__ import annotations

import math

import pytest

from botlab.bus import ChannelStats
from botlab.codes import DiagnosticLevel, GuidanceState, PlanCode
from botlab.messages import (
    Diagnostic,
    GuidanceStatus,
    MotorPwm,
    MotorVelocities,
    PlannerStatus,
    SimStatus,
    WheelTelemetry,
)
from botlab.types import Pose2D
from server.model.alerts import Alert
from server.model.missions import Mission
from server.station.monitor import Monitor, StallDetector
from server.station.state import GroundState


class Clock:
    """A stepped clock (`botlab.clock.Clock`)."""

    def __init__(self) -> None:
        self.t = 100.0
        self.started = True

    def now_s(self) -> float:
        return self.t


@pytest.fixture
def clock() -> Clock:
    return Clock()


@pytest.fixture
def stats() -> dict[str, ChannelStats]:
    return {}


@pytest.fixture
def state() -> GroundState:
    return GroundState()


@pytest.fixture
def monitor(state: GroundState, stats: dict[str, ChannelStats], clock: Clock) -> Monitor:
    return Monitor(state, stats, clock=clock)


def alert(state: GroundState, key: str) -> Alert:
    found = {a.key: a for a in state.alerts()}
    assert key in found, f"no alert {key}: {sorted(found)}"
    return found[key]


def test_diagnostics_raise_by_occurrence_and_ok_clears(
    state: GroundState, monitor: Monitor
) -> None:
    def report(level: DiagnosticLevel, occurrences: int, message: str) -> Diagnostic:
        return Diagnostic("slam", "match", level, message, occurrences, ("match_ratio",), (0.21,))

    monitor.on_diagnostic(report(DiagnosticLevel.WARN, 1, "poor scan matches"))
    a = alert(state, "slam:match")
    assert (a.level.name, a.source, a.count) == ("WARNING", "slam", 1)
    assert a.detail == "match_ratio: 0.21"
    monitor.on_diagnostic(report(DiagnosticLevel.WARN, 1, "poor scan matches, still"))
    assert alert(state, "slam:match").count == 1  # the same episode
    monitor.on_diagnostic(report(DiagnosticLevel.ERROR, 1, "SLAM is lost"))
    a = alert(state, "slam:match")
    assert a.level.name == "ERROR" and a.message == "SLAM is lost"
    monitor.on_diagnostic(report(DiagnosticLevel.OK, 1, "scans match the map"))
    a = alert(state, "slam:match")
    assert not a.active and a.message == "SLAM is lost; over: scans match the map"
    monitor.on_diagnostic(report(DiagnosticLevel.WARN, 2, "poor scan matches"))
    assert alert(state, "slam:match").count == 3 and alert(state, "slam:match").active


def test_each_new_wall_contact_is_an_occurrence(state: GroundState, monitor: Monitor) -> None:
    def sim(collisions: int) -> SimStatus:
        return SimStatus(1.0, "maze", Pose2D(), collisions, 1.0)

    monitor.on_sim(sim(0))
    assert state.alerts() == []
    monitor.on_sim(sim(2))
    a = alert(state, "bot:collision")
    assert a.count == 1 and "2 new, 2 since the sim started" in a.message
    monitor.on_sim(sim(2))
    monitor.on_sim(sim(3))
    assert alert(state, "bot:collision").count == 2
    monitor.on_sim(sim(0))  # a restarted sim
    monitor.on_sim(sim(1))
    assert alert(state, "bot:collision").count == 3


def test_a_pushing_wheel_that_does_not_turn_is_stalled(
    state: GroundState, monitor: Monitor
) -> None:
    def tel(t: float, duty: float, speed: float) -> WheelTelemetry:
        return WheelTelemetry(t, (0.2, 0.2), (speed, 0.2), (duty, 0.4), (0.0, 0.0))

    for k in range(20):  # 0.4 s of a wheel pushed against a wall at 50 Hz: not yet
        monitor.on_wheels(tel(k * 0.02, 0.6, 0.0))
    assert state.alerts() == []
    for k in range(20, 30):
        monitor.on_wheels(tel(k * 0.02, 0.6, 0.0))
    a = alert(state, "bot:stall")
    assert a.active and "left wheel (duty +0.60)" in a.message and a.count == 1
    monitor.on_wheels(tel(0.62, 0.6, 0.15))  # it turns again
    assert not alert(state, "bot:stall").active
    # a stock MBot's PWM and wheel speeds are not used once WHEEL_TELEMETRY came
    monitor.on_motor_pwm(MotorPwm(1.0, 0.9, -0.9))
    for k in range(40):
        monitor.on_motor_velocities(MotorVelocities(1.0 + k * 0.02, 0.0, 0.0))
    assert not alert(state, "bot:stall").active


def test_a_stock_mbot_stall_from_pwm_and_wheel_speeds(state: GroundState, monitor: Monitor) -> None:
    monitor.on_motor_pwm(MotorPwm(0.0, 0.1, -0.1))
    for k in range(40):
        monitor.on_motor_velocities(MotorVelocities(k * 0.02, 3.0, -3.0))
    assert state.alerts() == []  # low duty, turning
    monitor.on_motor_pwm(MotorPwm(1.0, 0.5, -0.5))
    for k in range(40):
        monitor.on_motor_velocities(MotorVelocities(1.0 + k * 0.02, 0.1, -0.1))
    assert "left wheel" in alert(state, "bot:stall").message
    assert "right wheel" in alert(state, "bot:stall").message


def test_the_stall_detector_restarts_with_the_bot_clock() -> None:
    d = StallDetector(0.25, 0.5)
    assert not d.update(10.0, (0.5, 0.0), (False, True))
    assert d.update(10.6, (0.5, 0.0), (False, True))
    assert not d.update(0.1, (0.5, 0.0), (False, True))  # the clock went back: a new push


def test_planner_answers_in_plain_words(state: GroundState, monitor: Monitor) -> None:
    state.set_goal(Pose2D(2.0, 1.0, 0.0))
    monitor.on_planner(PlannerStatus(PlanCode.GOAL_ADJUSTED, Pose2D(2.0, 1.3, 0.0)))
    a = alert(state, "planner:goal")
    assert a.level.name == "INFO" and "moved 0.30 m to the nearest free cell (2.00, 1.30)" in (
        a.message
    )
    monitor.on_planner(PlannerStatus(PlanCode.NO_PATH, Pose2D(5, 5, 0), message="goal enclosed"))
    a = alert(state, "planner:goal")
    assert (
        a.level.name == "WARNING"
        and a.message == "no path to the goal (5.00, 5.00) m: goal enclosed"
    )
    monitor.on_planner(PlannerStatus(PlanCode.GOAL_OUTSIDE_MAP, Pose2D(30, 0, 0)))
    assert alert(state, "planner:goal").message == "the goal (30.00, 0.00) m is outside the map"
    monitor.on_planner(PlannerStatus(PlanCode.PLANNED, Pose2D(1, 1, 0)))
    assert not alert(state, "planner:goal").active
    # while exploring, a refused frontier is routine
    explore = Mission("m1", "explore", "active", 0.0, [])
    state.update_status(mission=explore)
    monitor.on_planner(PlannerStatus(PlanCode.NO_PATH, Pose2D(5, 5, 0)))
    a = alert(state, "planner:goal")
    assert a.level.name == "INFO" and "it picks another" in a.message


def test_guidance_waiting_for_a_pose(state: GroundState, monitor: Monitor) -> None:
    monitor.on_guidance(
        GuidanceStatus(GuidanceState.WAITING_POSE, Pose2D(), message="pose 1.2 s old")
    )
    assert alert(state, "guidance:pose").message == "guidance holds the robot: pose 1.2 s old"
    monitor.on_guidance(GuidanceStatus(GuidanceState.FOLLOWING, Pose2D(), math.nan))
    assert not alert(state, "guidance:pose").active


def test_stale_poses_and_dropped_messages_on_the_tick(
    state: GroundState, monitor: Monitor, stats: dict[str, ChannelStats], clock: Clock
) -> None:
    monitor.on_pose("slam")
    monitor.on_pose("truth")  # never stale: it is only the sim's
    clock.t += 1.0
    monitor.tick()
    assert state.alerts() == []
    clock.t += 2.5
    monitor.tick()
    a = alert(state, "pose:slam")
    assert a.active and a.message == "stale pose: no SLAM_POSE for 4 s (is the slam node running?)"
    assert [x.key for x in state.alerts()] == ["pose:slam"]
    monitor.on_pose("slam")
    monitor.tick()
    assert not alert(state, "pose:slam").active
    stats["LIDAR"] = ChannelStats(received=9, decode_errors=2, last_error="malformed: short")
    monitor.tick()
    a = alert(state, "lcm:LIDAR")
    assert a.message == "2 messages dropped on LIDAR (2 in all; last: malformed: short)"
    monitor.tick()
    assert alert(state, "lcm:LIDAR").count == 1  # no new drops
    stats["LIDAR"].handler_errors = 1
    monitor.tick()
    assert alert(state, "lcm:LIDAR").count == 2
    state.update_status(replay=True)  # a recording's poses stop when it does: not an alert
    clock.t += 10
    monitor.tick()
    assert not alert(state, "pose:slam").active
