"""The mission state machine, stepped with events and a fake clock (no LCM)."""

from __future__ import annotations

import math

import pytest

from botlab.types import Pose2D
from server.missions import (
    CancelPath,
    ExplorationEvent,
    GuidanceEvent,
    MissionRunner,
    PlannerEvent,
    RequestPath,
    StartExploration,
    StopExploration,
)

PLANNED, NO_PATH, ADJUSTED = 1, 2, 4
FOLLOWING, REACHED, FAILED = 1, 3, 6


def wp(x: float, y: float) -> Pose2D:
    return Pose2D(x, y, math.nan)


def test_waypoints_advance_on_reached_for_the_planned_goal() -> None:
    runner = MissionRunner()
    mission, out = runner.create("waypoints", [wp(1, 0), wp(1, 1)], now=0.0)
    assert mission.state == "active" and isinstance(out[0], RequestPath)
    assert (out[0].goal.x, out[0].goal.y) == (1, 0)
    # the planner moves the goal a little (blocked cell); guidance reports that goal
    assert runner.on_planner(PlannerEvent(ADJUSTED, Pose2D(1.05, 0.0)), now=0.5) == []
    runner.on_pose(Pose2D(0, 0))
    runner.on_pose(Pose2D(0.6, 0))
    runner.on_pose(Pose2D(1.0, 0))
    assert runner.on_guidance(GuidanceEvent(FOLLOWING, Pose2D(1.05, 0)), now=1.0) == []
    out = runner.on_guidance(GuidanceEvent(REACHED, Pose2D(1.05, 0)), now=4.0)
    assert [type(c) for c in out] == [RequestPath]
    assert (out[0].goal.x, out[0].goal.y) == (1, 1)
    first = mission.waypoints[0]
    assert first.reached and first.time_s == pytest.approx(4.0)
    assert first.distance_m == pytest.approx(1.0)
    assert mission.current == 1 and mission.progress == pytest.approx(0.5)
    # the stale REACHED for waypoint 0 must not count for waypoint 1
    assert runner.on_guidance(GuidanceEvent(REACHED, Pose2D(1.05, 0)), now=4.1) == []
    runner.on_planner(PlannerEvent(PLANNED, Pose2D(1, 1)), now=4.2)
    assert runner.on_guidance(GuidanceEvent(REACHED, Pose2D(1, 1)), now=9.0) == []
    assert mission.state == "succeeded" and mission.progress == 1.0
    assert mission.finished_s == 9.0


def test_planner_no_path_fails_the_mission_and_starts_the_next() -> None:
    runner = MissionRunner()
    first, _ = runner.create("waypoints", [wp(3, 3)], now=0.0)
    second, _ = runner.create("waypoints", [wp(0, 1)], now=0.1)
    assert second.state == "pending"
    out = runner.on_planner(PlannerEvent(NO_PATH, Pose2D(3, 3), "blocked"), now=1.0)
    assert first.state == "failed" and "blocked" in first.message
    assert first.waypoints[0].reached is False
    assert isinstance(out[0], CancelPath) and isinstance(out[1], RequestPath)
    assert second.state == "active"


def test_planner_no_map_waits_for_the_map() -> None:
    runner = MissionRunner()
    mission, _ = runner.create("waypoints", [wp(1, 0)], now=0.0)
    assert runner.on_planner(PlannerEvent(5, Pose2D(1, 0), "no map yet"), now=0.5) == []
    assert mission.state == "active" and mission.waypoints[0].message == "no map yet"
    runner.on_planner(PlannerEvent(PLANNED, Pose2D(1, 0)), now=2.0)
    runner.on_guidance(GuidanceEvent(REACHED, Pose2D(1, 0)), now=5.0)
    assert mission.state == "succeeded"


def test_guidance_failed_for_our_goal_fails_but_for_another_goal_does_not() -> None:
    runner = MissionRunner()
    mission, _ = runner.create("waypoints", [wp(2, 0)], now=0.0)
    runner.on_planner(PlannerEvent(PLANNED, Pose2D(2, 0)), now=0.1)
    assert runner.on_guidance(GuidanceEvent(FAILED, Pose2D(-5, 5)), now=1.0) == []
    assert mission.state == "active"
    runner.on_guidance(GuidanceEvent(FAILED, Pose2D(2, 0), message="stuck"), now=2.0)
    assert mission.state == "failed" and "stuck" in mission.message


def test_a_waypoint_times_out() -> None:
    runner = MissionRunner(waypoint_timeout_s=10.0)
    mission, _ = runner.create("waypoints", [wp(2, 0)], now=0.0)
    runner.on_planner(PlannerEvent(PLANNED, Pose2D(2, 0)), now=0.5)
    assert runner.tick(now=9.0) == []
    assert isinstance(runner.tick(now=11.0)[0], CancelPath)
    assert mission.state == "failed" and "10 s" in mission.message


def test_an_unanswered_request_is_sent_again_until_the_planner_answers() -> None:
    runner = MissionRunner(plan_retry_s=2.0)
    runner.create("waypoints", [wp(1, 0)], now=0.0)
    assert runner.tick(now=1.0) == []
    (again,) = runner.tick(now=2.5)
    assert isinstance(again, RequestPath) and (again.goal.x, again.goal.y) == (1, 0)
    assert runner.tick(now=3.0) == []  # not before another plan_retry_s
    runner.on_planner(PlannerEvent(PLANNED, Pose2D(1, 0)), now=3.5)
    assert runner.tick(now=10.0) == []


def test_requests_stop_after_max_sends_for_a_silent_planner() -> None:
    runner = MissionRunner(plan_retry_s=1.0, max_sends=3)
    runner.create("waypoints", [wp(1, 0)], now=0.0)
    sent = sum(len(runner.tick(now=float(t))) for t in range(1, 20))
    assert sent == 2  # 3 in all with the first


def test_cancel_active_and_pending() -> None:
    runner = MissionRunner()
    first, _ = runner.create("waypoints", [wp(1, 0)], now=0.0)
    second, _ = runner.create("waypoints", [wp(2, 0)], now=0.0)
    assert runner.cancel(second.id, now=1.0) == []
    assert second.state == "cancelled"
    assert isinstance(runner.cancel(first.id, now=1.0)[0], CancelPath)
    assert first.state == "cancelled" and runner.active() is None
    with pytest.raises(KeyError):
        runner.cancel("nope", now=1.0)


def test_explore_mission_needs_exploring_before_it_accepts_completion() -> None:
    runner = MissionRunner()
    mission, out = runner.create("explore", [], now=0.0, return_home=True)
    assert out == [StartExploration(return_home=True)]
    # a COMPLETED left over from an earlier run is ignored
    runner.on_exploration(ExplorationEvent(3, 1), now=0.5)
    assert mission.state == "active"
    runner.on_exploration(ExplorationEvent(1, 0), now=1.0)
    assert mission.progress == pytest.approx(0.5)
    runner.on_exploration(ExplorationEvent(3, 1), now=30.0)
    assert mission.state == "succeeded"


def test_explore_start_is_repeated_until_the_explorer_reports() -> None:
    runner = MissionRunner(plan_retry_s=2.0)
    runner.create("explore", [], now=0.0)
    assert runner.tick(now=1.0) == []
    assert runner.tick(now=2.0) == [StartExploration(return_home=False)]
    runner.on_exploration(ExplorationEvent(1, 0), now=2.5)
    assert runner.tick(now=10.0) == []


def test_cancel_explore_sends_stop() -> None:
    runner = MissionRunner()
    mission, _ = runner.create("explore", [], now=0.0)
    assert runner.cancel_all(now=1.0) == [StopExploration()]
    assert mission.state == "cancelled"


def test_empty_waypoint_list_is_refused() -> None:
    with pytest.raises(ValueError, match="at least one"):
        MissionRunner().create("waypoints", [], now=0.0)


def test_collisions_are_counted_per_waypoint() -> None:
    runner = MissionRunner()
    runner.on_collisions(5)
    mission, _ = runner.create("waypoints", [wp(1, 0)], now=0.0)
    runner.on_collisions(7)
    assert mission.waypoints[0].collisions == 2
