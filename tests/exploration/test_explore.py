"""The exploration state machine on hand-made maps, with planner and tracker feedback."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from botlab.codes import ExplorationResult, ExplorationState, GuidanceState, PlanCode
from botlab.types import OccupancyGrid, Pose2D
from lcmtypes import exploration_status_t
from server.exploration.explore import (
    ExplorerCommand,
    ExplorerConfig,
    ExplorerInputs,
    ExplorerState,
    GuidanceFeedback,
    Phase,
    PlannerFeedback,
    step,
)

FREE, UNKNOWN, WALL = -127, 0, 127
CFG = ExplorerConfig()
HOME = Pose2D(0.5, 0.5, 0.3, 0.0)


def grid_with(unknown_cols: slice | None) -> OccupancyGrid:
    cells = np.full((40, 80), FREE, dtype=np.int8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = WALL
    if unknown_cols is not None:
        cells[1:-1, unknown_cols] = UNKNOWN
    return OccupancyGrid(cells, 0.0, 0.0, 0.05)


def started(grid: OccupancyGrid) -> tuple[ExplorerState, Pose2D]:
    state, out = step(
        ExplorerState(), ExplorerInputs(None, None, command=ExplorerCommand(True)), CFG, 0.0
    )
    assert state.phase is Phase.INITIALIZING
    assert out.request is None
    state, out = step(state, ExplorerInputs(HOME, grid, grid_is_new=True), CFG, 1.0)
    assert state.phase is Phase.EXPLORING_MAP
    assert out.request is not None
    return state, out.request


def test_phase_codes_match_exploration_status_t() -> None:
    for name in ("INITIALIZING", "EXPLORING_MAP", "RETURNING_HOME", "COMPLETED_EXPLORATION"):
        assert Phase[name] == getattr(exploration_status_t, "STATE_" + name)
    assert Phase.FAILED_EXPLORATION == exploration_status_t.STATE_FAILED_EXPLORATION
    for name in ("IN_PROGRESS", "COMPLETE", "FAILED"):
        assert ExplorationResult[name] == getattr(exploration_status_t, "STATUS_" + name)


def test_wire_status_reports_a_stop_as_a_failed_exploration() -> None:
    for phase in Phase:
        state = ExplorerState(phase=phase)
        wire_state, result = state.wire_status
        if phase is Phase.IDLE:
            assert (wire_state, result) == (
                ExplorationState.FAILED_EXPLORATION,
                ExplorationResult.FAILED,
            )
        else:
            assert (wire_state.name, result) == (phase.name, state.status)


def test_explores_then_returns_home_then_completes() -> None:
    state, goal = started(grid_with(slice(50, 79)))
    assert 2.3 < goal.x < 2.6  # the free column next to the unknown part
    assert state.home == HOME
    # the map fills in: no frontier left → home
    done = grid_with(None)
    state, out = step(state, ExplorerInputs(Pose2D(2.4, 1.0), done, grid_is_new=True), CFG, 5.0)
    assert state.phase is Phase.RETURNING_HOME
    assert out.request is not None
    assert (out.request.x, out.request.y, out.request.theta) == (HOME.x, HOME.y, HOME.theta)
    home_fb = GuidanceFeedback(GuidanceState.REACHED, (HOME.x, HOME.y))
    state, out = step(state, ExplorerInputs(HOME, done, guidance=home_fb), CFG, 20.0)
    assert state.phase is Phase.COMPLETED_EXPLORATION
    assert state.status is ExplorationResult.COMPLETE


def test_without_return_home_completes_where_it_is() -> None:
    cmd = ExplorerCommand(True, return_home=False)
    state, _ = step(ExplorerState(), ExplorerInputs(None, None, command=cmd), CFG, 0.0)
    state, out = step(state, ExplorerInputs(HOME, grid_with(None), grid_is_new=True), CFG, 1.0)
    assert state.phase is Phase.COMPLETED_EXPLORATION
    assert out.stop


def test_unplannable_goal_is_excluded_and_another_chosen() -> None:
    grid = grid_with(slice(50, 79))
    grid.cells[1:-1, 2:4] = UNKNOWN  # a second frontier, behind the robot
    state, first = step(*started_args(grid))
    assert first.request is not None
    fb = PlannerFeedback(PlanCode.NO_PATH, (first.request.x, first.request.y))
    state, out = step(state, ExplorerInputs(HOME, grid, planner=(fb,)), CFG, 2.0)
    assert (first.request.x, first.request.y) in state.excluded
    assert out.request is not None
    assert abs(out.request.x - first.request.x) > 1.0


def started_args(
    grid: OccupancyGrid,
) -> tuple[ExplorerState, ExplorerInputs, ExplorerConfig, float]:
    state, _ = step(
        ExplorerState(), ExplorerInputs(None, None, command=ExplorerCommand(True)), CFG, 0.0
    )
    return state, ExplorerInputs(HOME, grid, grid_is_new=True), CFG, 1.0


def test_goal_kept_while_its_frontier_exists() -> None:
    grid = grid_with(slice(50, 79))
    state, goal = started(grid)
    planned = PlannerFeedback(PlanCode.PLANNED, (goal.x, goal.y))
    state, out = step(
        state, ExplorerInputs(HOME, grid, grid_is_new=True, planner=(planned,)), CFG, 3.0
    )
    assert out.request is None
    assert not state.awaiting_plan
    assert state.goals_sent == 1


def test_tracker_failure_drops_the_goal() -> None:
    grid = grid_with(slice(50, 79))
    state, goal = started(grid)
    fb = GuidanceFeedback(GuidanceState.FAILED, (goal.x, goal.y))
    state, _ = step(state, ExplorerInputs(HOME, grid, guidance=fb), CFG, 3.0)
    assert (goal.x, goal.y) in state.excluded


def test_no_map_times_out_to_failed() -> None:
    state, _ = step(
        ExplorerState(), ExplorerInputs(None, None, command=ExplorerCommand(True)), CFG, 0.0
    )
    state, out = step(state, ExplorerInputs(None, None), CFG, CFG.init_timeout_s + 1.0)
    assert state.phase is Phase.FAILED_EXPLORATION
    assert state.status is ExplorationResult.FAILED
    assert out.stop


def test_stop_command_stops() -> None:
    state, _ = started(grid_with(slice(50, 79)))
    state, out = step(state, ExplorerInputs(HOME, None, command=ExplorerCommand(False)), CFG, 4.0)
    assert state.phase is Phase.IDLE
    assert out.stop


def test_a_far_frontier_gets_time_for_its_planned_length() -> None:
    """60 s is the least a frontier goal gets; a path of 30 m planned to it gets 300 s."""
    grid = grid_with(slice(50, 79))
    for length_m, kept_at_s in ((math.nan, None), (3.0, None), (30.0, 250.0)):
        state, goal = started(grid)
        planned = PlannerFeedback(PlanCode.PLANNED, (goal.x, goal.y), length_m)
        state, _ = step(state, ExplorerInputs(HOME, grid, planner=(planned,)), CFG, 3.0)
        later, _ = step(state, ExplorerInputs(HOME, grid), CFG, 3.0 + 90.0)
        if kept_at_s is None:
            assert later.goal is None or (later.goal.x, later.goal.y) != (goal.x, goal.y)
            assert (goal.x, goal.y) in later.excluded
        else:
            assert later.goal is not None and (later.goal.x, later.goal.y) == (goal.x, goal.y)
            last, _ = step(state, ExplorerInputs(HOME, grid), CFG, 3.0 + 310.0)
            assert (goal.x, goal.y) in last.excluded


def planned_goal(grid: OccupancyGrid) -> tuple[ExplorerState, Pose2D]:
    state, goal = started(grid)
    planned = PlannerFeedback(PlanCode.PLANNED, (goal.x, goal.y))
    state, out = step(state, ExplorerInputs(HOME, grid, planner=(planned,)), CFG, 2.0)
    assert out.request is None and not state.awaiting_plan
    return state, goal


def test_a_goal_the_robot_stands_on_is_done_whatever_guidance_says() -> None:
    grid = grid_with(slice(50, 79))
    state, goal = planned_goal(grid)
    there = Pose2D(goal.x - 0.05, goal.y + 0.05, 0.0)
    following = GuidanceFeedback(GuidanceState.FOLLOWING, (goal.x, goal.y))
    state, out = step(state, ExplorerInputs(there, grid, guidance=following), CFG, 3.0)
    assert (goal.x, goal.y) in state.excluded
    assert out.request is not None, "on to the next goal (here: home)"


def test_a_robot_left_standing_short_of_its_goal_moves_on() -> None:
    """Guidance REACHED a goal other than ours (a path the planner ended elsewhere) and the
    robot stands 1 m short of our goal, whose frontier is still there: the explorer gives the
    goal up after `stopped_timeout_s`, not after the goal's own timeout."""
    grid = grid_with(slice(50, 79))
    state, goal = planned_goal(grid)
    short = Pose2D(goal.x - 1.0, goal.y, 0.0)
    elsewhere = GuidanceFeedback(GuidanceState.REACHED, (short.x, short.y))
    t_s, moved_on_s = 3.0, math.nan
    while t_s < 3.0 + 2 * CFG.stopped_timeout_s:
        # a status each step, the map each second
        fresh = t_s == int(t_s)
        inputs = ExplorerInputs(short, grid, grid_is_new=fresh, guidance=elsewhere)
        state, out = step(state, inputs, CFG, t_s)
        if out.request is not None:
            moved_on_s = t_s
            break
        t_s += 0.5
    assert moved_on_s == 3.0 + CFG.stopped_timeout_s
    assert (goal.x, goal.y) in state.excluded
    assert CFG.stopped_timeout_s < CFG.goal_timeout_s / 4


def test_a_robot_driving_to_its_goal_keeps_it() -> None:
    grid = grid_with(slice(50, 79))
    state, goal = planned_goal(grid)
    far = Pose2D(goal.x - 1.5, goal.y, 0.0)
    following = GuidanceFeedback(GuidanceState.FOLLOWING, (goal.x, goal.y))
    for k in range(40):
        inputs = ExplorerInputs(far, grid, grid_is_new=k % 2 == 0, guidance=following)
        state, out = step(state, inputs, CFG, 3.0 + 0.5 * k)
        assert out.request is None
    assert not state.excluded


def test_a_late_answer_about_the_previous_goal_is_not_taken_for_the_new_one() -> None:
    grid = grid_with(slice(50, 79))
    state, goal = started(grid)
    previous = (goal.x, goal.y + 0.5)  # the last frontier goal, a replan of it answered late
    late = PlannerFeedback(PlanCode.PLANNED, previous, 3.0)
    state, _ = step(state, ExplorerInputs(HOME, grid, planner=(late,)), CFG, 2.0)
    assert state.awaiting_plan and state.goal is not None
    assert (state.goal.x, state.goal.y) == (goal.x, goal.y)
    ours = PlannerFeedback(PlanCode.PLANNED, (goal.x, goal.y), 2.0)
    state, _ = step(state, ExplorerInputs(HOME, grid, planner=(ours,)), CFG, 2.5)
    assert not state.awaiting_plan
    # guidance reaching our goal is recognised (not the previous one's place)
    reached = GuidanceFeedback(GuidanceState.REACHED, (goal.x, goal.y))
    state, out = step(state, ExplorerInputs(HOME, grid, guidance=reached), CFG, 3.0)
    assert (goal.x, goal.y) in state.excluded and out.request is not None


def test_a_goal_the_planner_moved_out_of_a_wall_is_followed_there() -> None:
    grid = grid_with(slice(50, 79))
    state, goal = started(grid)
    moved = (goal.x - 0.3, goal.y)
    adjusted = PlannerFeedback(PlanCode.GOAL_ADJUSTED, moved, 2.0)
    state, _ = step(state, ExplorerInputs(HOME, grid, planner=(adjusted,)), CFG, 2.0)
    assert not state.awaiting_plan and state.goal is not None
    assert (state.goal.x, state.goal.y) == moved


def test_a_goal_is_kept_while_its_frontier_is_there_though_the_frontier_changes_shape() -> None:
    """The map shows part of the unknown side: the frontier's middle (where its goal cell is
    chosen) moves by a metre, but the frontier still runs past the goal: no new goal (each one
    was a new path and a turn to join it)."""
    grid = grid_with(slice(50, 79))
    state, goal = planned_goal(grid)
    grown = grid_with(slice(50, 79))
    grown.cells[25:-1, 50:79] = FREE  # the upper part of the unknown side is seen now
    far = Pose2D(goal.x - 1.5, goal.y, 0.0)
    for cfg, kept in ((replace(CFG, keep_by_cluster=True), True), (CFG, False)):
        _, out = step(state, ExplorerInputs(far, grown, grid_is_new=True), cfg, 4.0)
        assert (out.request is None) is kept


def test_a_plan_to_the_previous_goal_after_ours_asks_for_ours_again() -> None:
    """Guidance, not yet on our new goal's path, asked for a replan of its old goal: the
    planner's newest plan goes there. The explorer asks for its goal again; a late answer about
    the old goal before ours does not."""
    grid = grid_with(slice(50, 79))
    state, goal = started(grid)
    ours = PlannerFeedback(PlanCode.PLANNED, (goal.x, goal.y), 2.0)
    old = PlannerFeedback(PlanCode.PLANNED, (goal.x - 1.0, goal.y), 1.0)
    later, out = step(state, ExplorerInputs(HOME, grid, planner=(old, ours)), CFG, 2.0)
    assert out.request is None and not later.awaiting_plan
    taken, out = step(state, ExplorerInputs(HOME, grid, planner=(ours, old)), CFG, 2.0)
    assert out.request is not None and (out.request.x, out.request.y) == (goal.x, goal.y)
    assert taken.awaiting_plan
    _, out = step(later, ExplorerInputs(HOME, grid, planner=(old,)), CFG, 3.0)
    assert out.request is not None and (out.request.x, out.request.y) == (goal.x, goal.y)


def test_an_unanswered_goal_is_asked_for_again_then_given_up_though_maps_keep_coming() -> None:
    grid = grid_with(slice(50, 79))
    state, goal = started(grid)  # asked at 1 s
    asked: list[float] = []
    t_s = 1.5
    while t_s < 30.0 and (goal.x, goal.y) not in state.excluded:
        state, out = step(state, ExplorerInputs(HOME, grid, grid_is_new=True), CFG, t_s)
        if out.request is not None and (out.request.x, out.request.y) == (goal.x, goal.y):
            asked.append(t_s)
        t_s += 0.5
    timeout_s = CFG.planner_timeout_s
    assert asked == [1.0 + timeout_s + 0.5, 1.0 + 2 * timeout_s + 1.0]
    assert t_s - 0.5 == 1.0 + 3 * timeout_s + 1.5, "given up after the third ask"
