"""The exploration's figures from its state, map and pose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab.types import OccupancyGrid, Pose2D
from server.exploration.explore import ExplorerState, Phase
from server.exploration.progress import exploration_progress
from server.planning.config import PlannerConfig


def test_areas_counts_and_goal_distance() -> None:
    cells = np.zeros((40, 50), dtype=np.int8)
    cells[:10, :20] = -100  # 200 free cells
    cells[10, :30] = 100  # 30 wall cells
    cells[20, :5] = 5  # faint: neither free nor a wall at the default thresholds
    grid = OccupancyGrid(cells, 0.0, 0.0, 0.05)
    state = ExplorerState(
        phase=Phase.EXPLORING_MAP,
        started_s=10.0,
        goal=Pose2D(3.0, 4.0, 0.0),
        goal_travel_m=5.5,
        frontiers_left=3,
        frontier_cells=42,
        goals_sent=4,
        excluded=((1.0, 1.0),),
        message="to a frontier",
    )
    p = exploration_progress(state, grid, Pose2D(0.0, 0.0, 0.0), PlannerConfig(), 25.0)
    assert p.known_free_m2 == pytest.approx(200 * 0.05**2)
    assert p.known_occupied_m2 == pytest.approx(30 * 0.05**2)
    assert (p.frontiers, p.frontier_cells, p.goals_sent, p.goals_dropped) == (3, 42, 4, 1)
    assert p.goal_distance_m == pytest.approx(5.0) and p.goal_travel_m == 5.5
    assert p.elapsed_s == pytest.approx(15.0) and p.t == 25.0 and p.message == "to a frontier"


def test_no_map_no_goal_and_a_finished_exploration() -> None:
    done = ExplorerState(phase=Phase.COMPLETED_EXPLORATION, started_s=1.0)
    p = exploration_progress(done, None, None, PlannerConfig(), 9.0)
    assert (p.known_free_m2, p.known_occupied_m2) == (0.0, 0.0)
    assert math.isnan(p.goal_distance_m) and math.isnan(p.goal_travel_m)
    assert math.isnan(p.elapsed_s)
