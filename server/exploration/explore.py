"""The exploration mission: drive to frontiers until none is reachable, then return home.

A pure state machine in the MBot's exploration states (INITIALIZING, EXPLORING_MAP,
RETURNING_HOME, COMPLETED_EXPLORATION, FAILED_EXPLORATION): `step(state, inputs, cfg, now_s)`
returns the new state and what to do (a goal to request from the planner, or stop). It picks a
frontier (`server.exploration.frontier`), keeps it while its cluster exists (a goal is usually
dropped before it is reached: the frontier vanishes as the robot gets close and sees it), and
gives up on goals the planner cannot reach, the tracker fails on, or that take too long.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace

from botlab.codes import ExplorationResult, ExplorationState, GuidanceState, PlanCode
from botlab.types import OccupancyGrid, Pose2D
from server.exploration.frontier import Frontier, FrontierConfig, find_frontiers
from server.planning.config import PlannerConfig

SAME_GOAL_M = 0.02
"""A planner status whose goal is this close to ours is about ours, m (the planner's path ends
at the goal asked for unless it reports GOAL_ADJUSTED)."""


class Phase(enum.IntEnum):
    """Exploration states: the MBot's (`botlab.codes.ExplorationState`) and IDLE."""

    INITIALIZING = ExplorationState.INITIALIZING.value
    EXPLORING_MAP = ExplorationState.EXPLORING_MAP.value
    RETURNING_HOME = ExplorationState.RETURNING_HOME.value
    COMPLETED_EXPLORATION = ExplorationState.COMPLETED_EXPLORATION.value
    FAILED_EXPLORATION = ExplorationState.FAILED_EXPLORATION.value
    IDLE = -1
    """Not started, or stopped by request; not an MBot state (see `ExplorerState.wire_status`)."""


@dataclass(frozen=True, kw_only=True)
class ExplorerConfig:
    """Settings of the exploration mission.

    Attributes:
        frontier: Frontier detection settings.
        planner: Planner settings (thresholds and inflation must match the planner node's).
        reselect_interval_s: Frontiers are recomputed at most this often, s.
        keep_radius_m: The current goal is kept while a frontier goal lies this close to it, m
            (with `keep_by_cluster`, a frontier cell).
        keep_by_cluster: Keep the goal while its frontier's cells are near it, not only while
            the cluster's chosen goal cell is: a long frontier's goal cell (nearest its
            centroid) moves as the cluster grows and shrinks, and the goal was re-chosen (a new
            path, a turn to join it) nearly every map.
        switch_margin_m: ... unless another frontier is cheaper by more than this, m.
        goal_timeout_s: A frontier goal not done within this time is given up, s (at least:
            see `goal_time_per_m_s`).
        goal_time_per_m_s: ... or within this many seconds per metre of the path the planner
            planned to it, if longer (a building-scale floor: frontiers 30 m away), s/m (10: a
            third of guidance's 0.3 m/s cruise).
        home_timeout_s: The way home (which can cross the whole map) is asked for again after
            this long, s.
        planner_timeout_s: A request the planner does not answer within this is sent again, s
            (also while frontiers are recomputed on every map: before, a new map each second
            kept the request from ever being sent again, and the goal from timing out).
        max_plan_asks: A frontier goal asked for this many times without an answer that names
            it is given up.
        init_timeout_s: Without a map and a pose this long after START, exploration fails, s.
        reach_tolerance_m: A REACHED status counts for our goal if its goal is this close, m;
            so does the robot standing this close to it.
        stopped_timeout_s: A planned goal the robot is not driving to (guidance reports
            REACHED, IDLE or FAILED, for whatever path, this long) is given up, s: without it a
            robot that stopped short of its goal, or whose REACHED was for a goal the planner
            placed elsewhere, stood still until the goal's timeout (30–60 s a goal on a 30 m
            floor) while its frontier stayed.
        max_home_attempts: Tries to plan home before giving up.
    """

    frontier: FrontierConfig = field(default_factory=FrontierConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    reselect_interval_s: float = 1.0
    keep_radius_m: float = 0.4
    keep_by_cluster: bool = False
    switch_margin_m: float = 1.0
    goal_timeout_s: float = 60.0
    goal_time_per_m_s: float = 10.0
    home_timeout_s: float = 240.0
    planner_timeout_s: float = 5.0
    max_plan_asks: int = 3
    init_timeout_s: float = 30.0
    reach_tolerance_m: float = 0.15
    stopped_timeout_s: float = 5.0
    max_home_attempts: int = 5


@dataclass(frozen=True)
class PlannerFeedback:
    """A PLANNER_STATUS: result code, the goal planned to (x, y), m, and the path's length, m
    (NaN: not given)."""

    result: PlanCode
    goal_xy_m: tuple[float, float]
    path_length_m: float = math.nan


@dataclass(frozen=True)
class GuidanceFeedback:
    """A GUIDANCE_STATUS: state code and the goal followed (x, y), m."""

    state: GuidanceState
    goal_xy_m: tuple[float, float]


@dataclass(frozen=True)
class ExplorerCommand:
    """An EXPLORATION_CMD: start (True) or stop, and whether to return home at the end."""

    start: bool
    return_home: bool = True


@dataclass(frozen=True)
class ExplorerInputs:
    """What the explorer sees at one step.

    Attributes:
        pose: Latest robot pose (map frame), or None.
        grid: Latest SLAM map, or None.
        grid_is_new: True if `grid` arrived since the last step.
        command: An EXPLORATION_CMD received since the last step.
        planner: PLANNER_STATUS messages received since the last step, oldest first.
        guidance: The latest GUIDANCE_STATUS, if one arrived since the last step.
    """

    pose: Pose2D | None
    grid: OccupancyGrid | None
    grid_is_new: bool = False
    command: ExplorerCommand | None = None
    planner: tuple[PlannerFeedback, ...] = ()
    guidance: GuidanceFeedback | None = None


@dataclass(frozen=True)
class ExplorerOutput:
    """What to do now.

    Attributes:
        request: A goal to send as PATH_REQUEST, or None.
        stop: True to stop the robot (an empty CONTROLLER_PATH).
        note: Human-readable reason for a change, or "".
    """

    request: Pose2D | None = None
    stop: bool = False
    note: str = ""


@dataclass(frozen=True)
class ExplorerState:
    """Everything the explorer remembers.

    Attributes:
        phase: Current state.
        return_home: Drive home when the map is complete.
        home: Pose at START (map frame).
        goal: The goal requested last (map frame), or None.
        goal_since_s: When it was requested, s.
        goal_time_s: Time allowed for it, s (`goal_timeout_s`, more for a long planned path).
        awaiting_plan: True until the planner answers the request.
        excluded: Goals given up or reached without clearing their frontier, m.
        started_s: Time of START, s.
        last_select_s: Time frontiers were last computed, s.
        home_attempts: Tries to plan home so far.
        goals_sent: Frontier goals requested so far.
        frontiers_left: Reachable frontiers at the last computation.
        frontier_cells: Their frontier cells.
        goal_travel_m: Travel distance to the current frontier goal when it was chosen, m
            (NaN: no frontier goal).
        stopped_since_s: Since when guidance has not been driving to the planned goal, s
            (NaN: it is, or no goal).
        asked_s: When the goal was last asked for, s.
        plan_asks: Times it was asked for without an answer naming it.
        message: Human-readable state.
    """

    phase: Phase = Phase.IDLE
    return_home: bool = True
    home: Pose2D | None = None
    goal: Pose2D | None = None
    goal_since_s: float = 0.0
    goal_time_s: float = 0.0
    awaiting_plan: bool = False
    excluded: tuple[tuple[float, float], ...] = ()
    started_s: float = 0.0
    last_select_s: float = -math.inf
    home_attempts: int = 0
    goals_sent: int = 0
    frontiers_left: int = 0
    frontier_cells: int = 0
    goal_travel_m: float = math.nan
    stopped_since_s: float = math.nan
    asked_s: float = 0.0
    plan_asks: int = 0
    message: str = "idle"

    @property
    def status(self) -> ExplorationResult:
        if self.phase is Phase.COMPLETED_EXPLORATION:
            return ExplorationResult.COMPLETE
        if self.phase is Phase.FAILED_EXPLORATION:
            return ExplorationResult.FAILED
        return ExplorationResult.IN_PROGRESS

    @property
    def wire_status(self) -> tuple[ExplorationState, ExplorationResult]:
        """(state, status) as EXPLORATION_STATUS reports them.

        IDLE (stopped by request) is not an MBot state: it reports as a failed exploration,
        since it did not complete.
        """
        if self.phase is Phase.IDLE:
            return ExplorationState.FAILED_EXPLORATION, ExplorationResult.FAILED
        return ExplorationState(self.phase.value), self.status


def step(
    state: ExplorerState, inputs: ExplorerInputs, cfg: ExplorerConfig, now_s: float
) -> tuple[ExplorerState, ExplorerOutput]:
    """Advance the mission by one step.

    Args:
        state: The state after the previous step (start with `ExplorerState()`).
        inputs: Latest pose and map, and the feedback since the last step.
        cfg: Settings.
        now_s: Current time (the bot's clock), s.
    """
    if inputs.command is not None:
        state, out = _command(state, inputs.command, now_s)
        if out.stop:
            return state, out
    if state.phase is Phase.INITIALIZING:
        return _initialize(state, inputs, cfg, now_s)
    if state.phase is Phase.EXPLORING_MAP:
        return _explore(state, inputs, cfg, now_s)
    if state.phase is Phase.RETURNING_HOME:
        return _return_home(state, inputs, cfg, now_s)
    return state, ExplorerOutput()


def _command(
    state: ExplorerState, cmd: ExplorerCommand, now_s: float
) -> tuple[ExplorerState, ExplorerOutput]:
    if not cmd.start:
        return ExplorerState(message="stopped"), ExplorerOutput(stop=True, note="stopped")
    fresh = ExplorerState(
        phase=Phase.INITIALIZING,
        return_home=cmd.return_home,
        started_s=now_s,
        message="waiting for a map and a pose",
    )
    return fresh, ExplorerOutput(note="started")


def _initialize(
    state: ExplorerState, inputs: ExplorerInputs, cfg: ExplorerConfig, now_s: float
) -> tuple[ExplorerState, ExplorerOutput]:
    if inputs.pose is None or inputs.grid is None:
        if now_s - state.started_s > cfg.init_timeout_s:
            failed = replace(state, phase=Phase.FAILED_EXPLORATION, message="no map or pose")
            return failed, ExplorerOutput(stop=True, note="no map or pose")
        return state, ExplorerOutput()
    state = replace(state, phase=Phase.EXPLORING_MAP, home=inputs.pose, message="exploring")
    return _select(state, inputs.grid, inputs.pose, cfg, now_s, force=True)


def _near(a: tuple[float, float], b: tuple[float, float], radius_m: float) -> bool:
    return math.hypot(a[0] - b[0], a[1] - b[1]) <= radius_m


def _goal_feedback(
    state: ExplorerState, inputs: ExplorerInputs, cfg: ExplorerConfig
) -> tuple[ExplorerState, str]:
    """Apply planner and guidance feedback about the current goal: '', 'done' or 'failed'."""
    goal = state.goal
    if goal is None:
        return state, ""
    # A status names the goal planned to: ours exactly, unless the planner moved it out of a
    # wall (GOAL_ADJUSTED, up to its search radius). With the radius for every status, a late
    # answer about the previous frontier goal (a replan for it, 0.4–0.65 m off: consecutive
    # goals on one frontier are that close) was taken for ours, the goal moved there, and the
    # REACHED of our own goal was not recognised.
    for fb in inputs.planner:
        if not state.awaiting_plan:
            break
        if not _names_goal(fb, goal, cfg):
            continue  # about another goal (an earlier request, or a replan for it)
        if fb.result in (PlanCode.PLANNED, PlanCode.GOAL_ADJUSTED):
            allowed_s = cfg.goal_timeout_s
            if math.isfinite(fb.path_length_m):
                allowed_s = max(allowed_s, fb.path_length_m * cfg.goal_time_per_m_s)
            state = replace(
                state,
                awaiting_plan=False,
                goal=replace(goal, x=fb.goal_xy_m[0], y=fb.goal_xy_m[1]),
                goal_time_s=allowed_s,
            )
        elif fb.result in (PlanCode.NO_PATH, PlanCode.GOAL_OUTSIDE_MAP):
            return state, "failed"
    g = inputs.guidance
    goal = state.goal
    if (
        g is not None
        and goal is not None
        and _near(g.goal_xy_m, (goal.x, goal.y), cfg.reach_tolerance_m)
    ):
        if g.state == GuidanceState.REACHED:
            return state, "done"
        if g.state == GuidanceState.FAILED:
            return state, "failed"
    return state, ""


_NOT_DRIVING = (GuidanceState.REACHED, GuidanceState.IDLE, GuidanceState.FAILED)


def _stopped(
    state: ExplorerState, inputs: ExplorerInputs, cfg: ExplorerConfig, now_s: float
) -> tuple[ExplorerState, str]:
    """A planned goal the robot stands on, or is not driving to: '', 'done' or 'stopped'."""
    goal, pose, g = state.goal, inputs.pose, inputs.guidance
    if goal is None or state.awaiting_plan:
        return replace(state, stopped_since_s=math.nan), ""
    if pose is not None and _near((pose.x, pose.y), (goal.x, goal.y), cfg.reach_tolerance_m):
        return state, "done"
    # no news from guidance: as it was
    stopped = math.isfinite(state.stopped_since_s) if g is None else g.state in _NOT_DRIVING
    if not stopped:
        return replace(state, stopped_since_s=math.nan), ""
    since_s = state.stopped_since_s if math.isfinite(state.stopped_since_s) else now_s
    state = replace(state, stopped_since_s=since_s)
    return state, "not driven to" if now_s - since_s >= cfg.stopped_timeout_s else ""


def _names_goal(fb: PlannerFeedback, goal: Pose2D, cfg: ExplorerConfig) -> bool:
    """Whether a planner status is about `goal` (see `_goal_feedback`)."""
    adjusted_m = cfg.planner.goal_search_radius_m + cfg.reach_tolerance_m
    match_m = adjusted_m if fb.result == PlanCode.GOAL_ADJUSTED else SAME_GOAL_M
    return _near(fb.goal_xy_m, (goal.x, goal.y), match_m)


def _planner_taken_elsewhere(
    state: ExplorerState, inputs: ExplorerInputs, cfg: ExplorerConfig
) -> bool:
    """Whether the planner's newest plan is to a goal other than our planned one.

    Guidance asks for a replan of the goal it is following (a stray, a pose jump) and may not
    have our new goal's path yet: the planner then plans to the previous goal again, and the
    robot drove there and stood (its REACHED not ours) while the explorer waited on its goal.
    """
    goal = state.goal
    if goal is None or state.awaiting_plan:
        return False
    planned = [f for f in inputs.planner if f.result in (PlanCode.PLANNED, PlanCode.GOAL_ADJUSTED)]
    return bool(planned) and not _names_goal(planned[-1], goal, cfg)


def _explore(
    state: ExplorerState, inputs: ExplorerInputs, cfg: ExplorerConfig, now_s: float
) -> tuple[ExplorerState, ExplorerOutput]:
    state, outcome = _goal_feedback(state, inputs, cfg)
    if not outcome and _planner_taken_elsewhere(state, inputs, cfg):
        assert state.goal is not None
        again = replace(state, awaiting_plan=True, asked_s=now_s, plan_asks=1)
        return again, ExplorerOutput(
            request=state.goal, note="the planner was sent elsewhere: asking for our goal again"
        )
    if not outcome:
        state, outcome = _stopped(state, inputs, cfg, now_s)
    force = False
    if outcome and state.goal is not None:
        state = _drop_goal(state, outcome)
        force = True
    elif state.goal is not None and now_s - state.goal_since_s > max(
        cfg.goal_timeout_s, state.goal_time_s
    ):
        state = _drop_goal(state, "timed out")
        force = True
    unanswered = (
        state.goal is not None
        and state.awaiting_plan
        and now_s - state.asked_s > cfg.planner_timeout_s
    )
    if unanswered and not force:
        assert state.goal is not None
        if state.plan_asks < cfg.max_plan_asks:
            again = replace(state, asked_s=now_s, plan_asks=state.plan_asks + 1)
            return again, ExplorerOutput(request=state.goal)
        state = _drop_goal(state, "not answered by the planner")
        force = True
    if inputs.grid is None or inputs.pose is None:
        return state, ExplorerOutput()
    due = inputs.grid_is_new and now_s - state.last_select_s >= cfg.reselect_interval_s
    if force or due or state.goal is None:
        return _select(state, inputs.grid, inputs.pose, cfg, now_s, force=force)
    return state, ExplorerOutput()


def _drop_goal(state: ExplorerState, why: str) -> ExplorerState:
    assert state.goal is not None
    excluded = (*state.excluded, (state.goal.x, state.goal.y))
    return replace(
        state,
        goal=None,
        goal_travel_m=math.nan,
        stopped_since_s=math.nan,
        awaiting_plan=False,
        excluded=excluded,
        message=f"goal {why}",
    )


def _select(
    state: ExplorerState,
    grid: OccupancyGrid,
    pose: Pose2D,
    cfg: ExplorerConfig,
    now_s: float,
    *,
    force: bool,
) -> tuple[ExplorerState, ExplorerOutput]:
    current = state.goal
    near = (current.x, current.y) if current is not None and cfg.keep_by_cluster else None
    frontiers = find_frontiers(
        grid,
        (pose.x, pose.y),
        cfg.planner,
        cfg.frontier,
        exclude_xy_m=state.excluded,
        near_xy_m=near,
    )
    state = replace(
        state,
        last_select_s=now_s,
        frontiers_left=len(frontiers),
        frontier_cells=sum(f.size_cells for f in frontiers),
    )
    if not frontiers:
        return _finish_exploring(state, pose, now_s)
    best = frontiers[0]
    if current is not None and not force:
        kept = [
            f
            for f in frontiers
            if _near(f.goal_xy_m, (current.x, current.y), cfg.keep_radius_m)
            or f.near_m <= cfg.keep_radius_m
        ]
        if kept and kept[0].cost <= best.cost + cfg.switch_margin_m:
            return state, ExplorerOutput()
    return _request_frontier(state, best, pose, now_s)


def _request_frontier(
    state: ExplorerState, frontier: Frontier, pose: Pose2D, now_s: float
) -> tuple[ExplorerState, ExplorerOutput]:
    gx, gy = frontier.goal_xy_m
    heading = math.atan2(gy - pose.y, gx - pose.x)
    goal = Pose2D(gx, gy, heading, now_s)
    new = replace(
        state,
        goal=goal,
        goal_since_s=now_s,
        goal_time_s=0.0,
        awaiting_plan=True,
        stopped_since_s=math.nan,
        asked_s=now_s,
        plan_asks=1,
        goals_sent=state.goals_sent + 1,
        goal_travel_m=frontier.distance_m,
        message=f"to a frontier of {frontier.size_cells} cells, {frontier.distance_m:.1f} m away",
    )
    return new, ExplorerOutput(request=goal, note=new.message)


def _finish_exploring(
    state: ExplorerState, pose: Pose2D, now_s: float
) -> tuple[ExplorerState, ExplorerOutput]:
    if not state.return_home or state.home is None:
        done = replace(
            state,
            phase=Phase.COMPLETED_EXPLORATION,
            goal=None,
            goal_travel_m=math.nan,
            message="map complete",
        )
        return done, ExplorerOutput(stop=True, note="map complete")
    home = replace(state.home, t=now_s)
    new = replace(
        state,
        phase=Phase.RETURNING_HOME,
        goal=home,
        goal_travel_m=math.nan,
        goal_since_s=now_s,
        awaiting_plan=True,
        home_attempts=1,
        message="map complete; returning home",
    )
    return new, ExplorerOutput(request=home, note=new.message)


def _return_home(
    state: ExplorerState, inputs: ExplorerInputs, cfg: ExplorerConfig, now_s: float
) -> tuple[ExplorerState, ExplorerOutput]:
    state, outcome = _goal_feedback(state, inputs, cfg)
    if outcome == "done":
        done = replace(
            state, phase=Phase.COMPLETED_EXPLORATION, message="home; exploration complete"
        )
        return done, ExplorerOutput(note=done.message)
    timed_out = now_s - state.goal_since_s > (
        cfg.planner_timeout_s if state.awaiting_plan else cfg.home_timeout_s
    )
    if outcome == "failed" or timed_out:
        if state.home_attempts >= cfg.max_home_attempts or state.home is None:
            failed = replace(state, phase=Phase.FAILED_EXPLORATION, message="cannot get home")
            return failed, ExplorerOutput(stop=True, note=failed.message)
        home = replace(state.home, t=now_s)
        new = replace(
            state,
            goal=home,
            goal_since_s=now_s,
            awaiting_plan=True,
            home_attempts=state.home_attempts + 1,
        )
        return new, ExplorerOutput(request=home, note="retrying the way home")
    return state, ExplorerOutput()
