"""Goals on generated floors, in lockstep (`server.lockstep`: the outcome does not depend on
the machine's load): the goal checker's 0.10 m, and a robot started wedged against a wall.

The runs are `bench/maze.py`'s (`wedged_floor`, `drive_to_goal_lockstep`); their logs go to
artifacts/floor-goals-*/.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from maze_bench import maze_bench, report

GOAL_TOLERANCE_M = 0.10
"""The issue's goal tolerance, m."""


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_robot_started_wedged_against_a_wall_recovers_and_reaches_its_goal(
    tmp_path: Path, artifacts_dir: Path
) -> None:
    """Its edge 1.5 cm from a wall end it faces, inside the LIDAR's minimum range (it cannot see
    it), on a generated 20 × 20 m floor nobody drew, the goal 8–15 m off through unknown space:
    pushing against the wall is noticed (progress is translation, judged against the distance
    commanded), the robot backs off, and then reaches the goal, within 0.10 m in SLAM's
    estimate and in truth."""
    maze = maze_bench()
    world, goal = maze.wedged_floor(3, tmp_path)
    logs = artifacts_dir / "floor-goals-wedged-3"
    result = maze.drive_to_goal_lockstep(str(world), goal=goal, seed=3, log_dir=logs)
    assert result.outcome == "reached", report(result)
    assert result.recoveries >= 1, report(result)
    assert result.slam_goal_error_m <= GOAL_TOLERANCE_M, report(result)
    assert result.error_m <= GOAL_TOLERANCE_M, report(result)
