"""The mission state machine, stepped with events and a fake clock (no LCM)."""

from __future__ import annotations

import math
from typing import Any

import pytest

from botlab.codes import ExplorationResult, ExplorationState, GuidanceState, PlanCode
from botlab.messages import ExplorationProgress, ExplorationStatus, GuidanceStatus, PlannerStatus
from botlab.types import Pose2D
from server.model.missions import (
    CancelPath,
    Command,
    Mission,
    MissionRunner,
    RequestPath,
    StartExploration,
    StopExploration,
)

PLANNED, NO_PATH, ADJUSTED = PlanCode.PLANNED, PlanCode.NO_PATH, PlanCode.GOAL_ADJUSTED
FOLLOWING, REACHED, FAILED = GuidanceState.FOLLOWING, GuidanceState.REACHED, GuidanceState.FAILED


def PlannerEvent(code: PlanCode, goal: Pose2D, message: str = "") -> PlannerStatus:
    return PlannerStatus(code, goal, message=message)


def GuidanceEvent(state: GuidanceState, goal: Pose2D, message: str = "") -> GuidanceStatus:
    return GuidanceStatus(state, goal, message=message)


def ExplorationEvent(state: int, status: int) -> ExplorationStatus:
    return ExplorationStatus(ExplorationState(state), ExplorationResult(status))


def create(runner: MissionRunner, *args: Any, **kwargs: Any) -> tuple[Mission, list[Command]]:
    """`runner.create`, but the live mission (the runner hands out snapshots)."""
    snapshot, out = runner.create(*args, **kwargs)
    return runner.missions[snapshot.id], out


def wp(x: float, y: float) -> Pose2D:
    return Pose2D(x, y, math.nan)


def test_waypoints_advance_on_reached_for_the_planned_goal() -> None:
    runner = MissionRunner()
    mission, out = create(runner, "waypoints", [wp(1, 0), wp(1, 1)], now=0.0)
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
    assert mission.current == 1 and runner.get(mission.id).progress == pytest.approx(0.5)
    # the stale REACHED for waypoint 0 must not count for waypoint 1
    assert runner.on_guidance(GuidanceEvent(REACHED, Pose2D(1.05, 0)), now=4.1) == []
    runner.on_planner(PlannerEvent(PLANNED, Pose2D(1, 1)), now=4.2)
    # the end cancels the path: the planner forgets the goal, nothing stale stays shown
    assert runner.on_guidance(GuidanceEvent(REACHED, Pose2D(1, 1)), now=9.0) == [CancelPath()]
    assert mission.state == "succeeded" and runner.get(mission.id).progress == 1.0
    assert mission.finished_s == 9.0


def test_planner_no_path_fails_the_mission_and_starts_the_next() -> None:
    runner = MissionRunner()
    first, _ = create(runner, "waypoints", [wp(3, 3)], now=0.0)
    second, _ = create(runner, "waypoints", [wp(0, 1)], now=0.1)
    assert second.state == "pending"
    out = runner.on_planner(PlannerEvent(NO_PATH, Pose2D(3, 3), "blocked"), now=1.0)
    assert first.state == "failed" and "blocked" in first.message
    assert first.waypoints[0].reached is False
    assert isinstance(out[0], CancelPath) and isinstance(out[1], RequestPath)
    assert second.state == "active"


def test_planner_no_map_waits_for_the_map() -> None:
    runner = MissionRunner()
    mission, _ = create(runner, "waypoints", [wp(1, 0)], now=0.0)
    assert (
        runner.on_planner(PlannerEvent(PlanCode.NO_MAP, Pose2D(1, 0), "no map yet"), now=0.5) == []
    )
    assert mission.state == "active" and mission.waypoints[0].message == "no map yet"
    runner.on_planner(PlannerEvent(PLANNED, Pose2D(1, 0)), now=2.0)
    runner.on_guidance(GuidanceEvent(REACHED, Pose2D(1, 0)), now=5.0)
    assert mission.state == "succeeded"


def test_guidance_failed_for_our_goal_fails_but_for_another_goal_does_not() -> None:
    runner = MissionRunner()
    mission, _ = create(runner, "waypoints", [wp(2, 0)], now=0.0)
    runner.on_planner(PlannerEvent(PLANNED, Pose2D(2, 0)), now=0.1)
    assert runner.on_guidance(GuidanceEvent(FAILED, Pose2D(-5, 5)), now=1.0) == []
    assert mission.state == "active"
    runner.on_guidance(GuidanceEvent(FAILED, Pose2D(2, 0), message="stuck"), now=2.0)
    assert mission.state == "failed" and "stuck" in mission.message


def test_a_waypoint_times_out() -> None:
    runner = MissionRunner(waypoint_timeout_s=10.0)
    mission, _ = create(runner, "waypoints", [wp(2, 0)], now=0.0)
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


def test_on_sim_time_a_request_is_repeated_only_once_wall_seconds_passed_too() -> None:
    """A sim catching up in a burst (20 sim s in 0.2 wall s) must not spend the tries meant
    for a planner process that is still starting (it starts in wall time)."""
    runner = MissionRunner(plan_retry_s=2.0, max_sends=3)
    runner.create("waypoints", [wp(1, 0)], now=0.0)
    burst = [runner.tick(now=float(t), wall_s=100.0 + 0.01 * t) for t in range(1, 21)]
    assert all(out == [] for out in burst)
    (again,) = runner.tick(now=21.0, wall_s=102.5)
    assert isinstance(again, RequestPath)
    assert runner.tick(now=30.0, wall_s=103.0) == []  # 2 sim s, but 0.5 wall s since
    (third,) = runner.tick(now=31.0, wall_s=104.6)
    assert isinstance(third, RequestPath)
    assert runner.tick(now=60.0, wall_s=200.0) == []  # max_sends


def test_requests_stop_after_max_sends_for_a_silent_planner() -> None:
    runner = MissionRunner(plan_retry_s=1.0, max_sends=3)
    runner.create("waypoints", [wp(1, 0)], now=0.0)
    sent = sum(len(runner.tick(now=float(t))) for t in range(1, 20))
    assert sent == 2  # 3 in all with the first


def test_cancel_active_and_pending() -> None:
    runner = MissionRunner()
    first, _ = create(runner, "waypoints", [wp(1, 0)], now=0.0)
    second, _ = create(runner, "waypoints", [wp(2, 0)], now=0.0)
    assert runner.cancel(second.id, now=1.0) == []
    assert second.state == "cancelled"
    assert isinstance(runner.cancel(first.id, now=1.0)[0], CancelPath)
    assert first.state == "cancelled" and runner.active() is None
    with pytest.raises(KeyError):
        runner.cancel("nope", now=1.0)


def test_explore_mission_needs_exploring_before_it_accepts_completion() -> None:
    runner = MissionRunner()
    mission, out = create(runner, "explore", [], now=0.0, return_home=True)
    assert out == [StartExploration(return_home=True)]
    # a COMPLETED left over from an earlier run is ignored
    runner.on_exploration(ExplorationEvent(3, 1), now=0.5)
    assert mission.state == "active"
    runner.on_exploration(ExplorationEvent(1, 0), now=1.0)
    # no made-up share while exploring: the explorer's figures instead
    assert runner.get(mission.id).progress is None
    runner.on_exploration_progress(ExplorationProgress(known_free_m2=3.5, frontiers=4))
    figures = runner.get(mission.id).exploration
    assert figures is not None and (figures.known_free_m2, figures.frontiers) == (3.5, 4)
    assert runner.on_exploration(ExplorationEvent(3, 1), now=30.0) == [CancelPath()]
    assert mission.state == "succeeded" and runner.get(mission.id).progress == 1.0


def test_explore_start_is_repeated_until_the_explorer_reports() -> None:
    runner = MissionRunner(plan_retry_s=2.0)
    runner.create("explore", [], now=0.0)
    assert runner.tick(now=1.0) == []
    assert runner.tick(now=2.0) == [StartExploration(return_home=False)]
    runner.on_exploration(ExplorationEvent(1, 0), now=2.5)
    assert runner.tick(now=10.0) == []


def test_cancel_explore_sends_stop() -> None:
    runner = MissionRunner()
    mission, _ = create(runner, "explore", [], now=0.0)
    assert runner.cancel_all(now=1.0) == [StopExploration(), CancelPath()]
    assert mission.state == "cancelled"


def test_empty_waypoint_list_is_refused() -> None:
    with pytest.raises(ValueError, match="at least one"):
        MissionRunner().create("waypoints", [], now=0.0)


def test_collisions_are_counted_per_waypoint() -> None:
    runner = MissionRunner()
    runner.on_collisions(5)
    mission, _ = create(runner, "waypoints", [wp(1, 0)], now=0.0)
    runner.on_collisions(7)
    assert mission.waypoints[0].collisions == 2


def test_a_goal_is_a_one_waypoint_mission_that_replaces_the_running_ones() -> None:
    runner = MissionRunner(plan_retry_s=2.0, max_sends=3)
    waypoints, _ = create(runner, "waypoints", [wp(1, 0), wp(2, 0)], now=0.0)
    goal, out = runner.go_to(wp(0, 1), now=1.0)
    # the new request supersedes the waypoints' path: no CancelPath, the robot does not stop
    assert [type(c) for c in out] == [RequestPath] and (out[0].goal.x, out[0].goal.y) == (0, 1)
    assert waypoints.state == "cancelled" and goal.kind == "goal" and goal.state == "active"
    # an IDLE status answers no request: the goal is sent again
    runner.on_planner(PlannerEvent(PlanCode.IDLE, Pose2D(5, 5)), now=1.5)
    assert [type(c) for c in runner.tick(now=3.1)] == [RequestPath]
    runner.on_planner(PlannerEvent(PLANNED, Pose2D(0, 1.02)), now=3.5)
    assert runner.tick(now=9.0) == []
    runner.on_guidance(GuidanceEvent(REACHED, Pose2D(0, 1.02)), now=12.0)
    assert runner.get(goal.id).state == "succeeded"
    assert runner.latest(goals=False) is not None and runner.latest(goals=False).id == waypoints.id


def test_a_goal_during_an_exploration_stops_the_explorer_and_a_mission_replaces_a_goal() -> None:
    runner = MissionRunner()
    create(runner, "explore", [], now=0.0)
    goal, out = runner.go_to(wp(1, 1), now=1.0)
    assert [type(c) for c in out] == [StopExploration, RequestPath]
    mission, out = create(runner, "waypoints", [wp(2, 2)], now=2.0)
    assert mission.state == "active" and [type(c) for c in out] == [RequestPath]
    assert runner.get(goal.id).state == "cancelled"
    ended = runner.take_ended()
    assert [m.kind for m in ended] == ["explore", "goal"] and runner.take_ended() == []


def test_a_pause_holds_guidance_until_resume_then_plans_the_waypoint_again() -> None:
    runner = MissionRunner(plan_retry_s=2.0, waypoint_timeout_s=10.0)
    mission, _ = create(runner, "waypoints", [wp(1, 0), wp(2, 0)], now=0.0)
    runner.on_planner(PlannerEvent(PLANNED, Pose2D(1, 0)), now=0.5)
    assert runner.pause("the pose estimate was set", now=1.0) == [CancelPath()]
    assert runner.paused == "the pose estimate was set" and runner.get(mission.id).paused
    # while paused: statuses change nothing, nothing is re-sent, the waypoint does not time out
    assert runner.on_guidance(GuidanceEvent(REACHED, Pose2D(1, 0)), now=2.0) == []
    assert runner.on_planner(PlannerEvent(NO_PATH, Pose2D(1, 0)), now=2.0) == []
    assert runner.tick(now=30.0) == []
    assert mission.state == "active" and mission.current == 0
    out = runner.resume(now=31.0)
    assert [type(c) for c in out] == [RequestPath]
    assert (out[0].goal.x, out[0].goal.y) == (1, 0)
    assert runner.paused == "" and not runner.get(mission.id).paused
    assert runner.tick(now=32.0) == []  # the pause's 30 s did not count toward the timeout
    assert runner.resume(now=33.0) == []  # not paused: nothing to do


def test_a_pause_stops_an_exploration_and_resume_starts_it_again() -> None:
    runner = MissionRunner()
    mission, _ = create(runner, "explore", [], now=0.0, return_home=True)
    runner.on_exploration(ExplorationEvent(1, 0), now=1.0)
    assert runner.pause("the pose estimate was set", now=2.0) == [StopExploration(), CancelPath()]
    # the explorer reports its stop as a failure: that does not end the paused mission
    runner.on_exploration(ExplorationEvent(4, 2), now=2.5)
    assert mission.state == "active"
    assert runner.resume(now=3.0) == [StartExploration(return_home=True)]
    runner.on_exploration(ExplorationEvent(4, 2), now=3.5)  # a left-over status
    assert mission.state == "active"


def test_a_goal_ends_the_pause_and_without_a_mission_a_pause_only_cancels_the_path() -> None:
    runner = MissionRunner()
    assert runner.pause("the pose estimate was set", now=0.0) == [CancelPath()]
    assert runner.paused
    _, out = runner.go_to(Pose2D(1, 1, math.nan), now=1.0)
    assert [type(c) for c in out] == [RequestPath] and runner.paused == ""
    runner.pause("the pose estimate was set", now=2.0)
    runner.cancel_all(now=3.0)
    assert runner.paused == ""


def test_goals_are_numbered_apart_so_the_missions_numbers_have_no_gaps() -> None:
    """Issue 22.8: a goal clicked between two missions took a mission number (the second
    mission was "m3")."""
    runner = MissionRunner()
    first, _ = runner.create("waypoints", [wp(1, 0)], now=0.0)
    goal, _ = runner.go_to(wp(0.5, 0.5), now=1.0)
    again, _ = runner.go_to(wp(0.6, 0.5), now=2.0)
    second, _ = runner.create("explore", [], now=3.0)
    assert [first.id, second.id] == ["m1", "m2"]
    assert [goal.id, again.id] == ["g1", "g2"]
    assert {m.id: m.kind for m in runner.all()} == {
        "m1": "waypoints",
        "g1": "goal",
        "g2": "goal",
        "m2": "explore",
    }
