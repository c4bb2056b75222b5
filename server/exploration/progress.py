"""The figures behind an exploration, for EXPLORATION_PROGRESS (the operator's progress).

Pure: the explorer's state, its latest map and pose in, `botlab.messages.ExplorationProgress`
out. The known areas use the planner's thresholds, as the frontiers do.
"""

from __future__ import annotations

import math

import numpy as np

from botlab.messages import ExplorationProgress
from botlab.types import OccupancyGrid, Pose2D
from server.exploration.explore import ExplorerState, Phase
from server.planning.config import PlannerConfig


def known_areas_m2(grid: OccupancyGrid, planner: PlannerConfig) -> tuple[float, float]:
    """(free, occupied) area of `grid`, m²: log-odds below the free threshold, above the
    occupied one."""
    cell_m2 = grid.cell_size_m**2
    free = int(np.count_nonzero(grid.cells < planner.free_threshold))
    occupied = int(np.count_nonzero(grid.cells > planner.occupied_threshold))
    return free * cell_m2, occupied * cell_m2


def exploration_progress(
    state: ExplorerState,
    grid: OccupancyGrid | None,
    pose: Pose2D | None,
    planner: PlannerConfig,
    now_s: float,
    stamp_s: float | None = None,
) -> ExplorationProgress:
    """The figures of `state` at `now_s` (the explorer's local clock, s, as its timers) with
    the latest map and pose, stamped `stamp_s` (the bot's clock; default `now_s`)."""
    free_m2, occupied_m2 = (0.0, 0.0) if grid is None else known_areas_m2(grid, planner)
    goal = state.goal
    distance = (
        math.nan if goal is None or pose is None else math.hypot(goal.x - pose.x, goal.y - pose.y)
    )
    active = state.phase in (Phase.INITIALIZING, Phase.EXPLORING_MAP, Phase.RETURNING_HOME)
    return ExplorationProgress(
        known_free_m2=free_m2,
        known_occupied_m2=occupied_m2,
        frontiers=state.frontiers_left,
        frontier_cells=state.frontier_cells,
        goal_distance_m=distance,
        goal_travel_m=state.goal_travel_m,
        goals_sent=state.goals_sent,
        goals_dropped=len(state.excluded),
        elapsed_s=max(0.0, now_s - state.started_s) if active else math.nan,
        message=state.message,
        t=now_s if stamp_s is None else stamp_s,
    )
