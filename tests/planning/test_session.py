"""The planner node's rules without LCM: plan, replan on blocked maps, same-goal replans, fails."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from botlab.codes import PlanCode
from botlab.types import OccupancyGrid, Pose2D
from server.planning.config import PlannerConfig
from server.planning.session import PlannerSession

CELL_M = 0.05


def room_grid(t: float = 0.0) -> OccupancyGrid:
    """A 4 x 2 m room with a wall in the middle, open at the top and bottom."""
    cells = np.full((40, 80), -127, dtype=np.int8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = 127
    cells[8:32, 40] = 127
    return OccupancyGrid(cells, 0.0, 0.0, CELL_M, t)


def session() -> PlannerSession:
    return PlannerSession(cfg=PlannerConfig(inflation_radius_m=0.08))


GOAL = Pose2D(3.5, 1.0, 1.0)


def test_plans_from_pose_to_goal_with_headings() -> None:
    s = session()
    s.on_map(room_grid(t=5.0), now_s=0.0)
    s.on_slam_pose(Pose2D(0.5, 1.0, 0.3, t=5.5), now_s=0.1)
    out = s.on_request(GOAL, now_s=0.2)
    assert out.status.result == PlanCode.PLANNED
    assert (out.path[0].x, out.path[0].y, out.path[0].theta) == (0.5, 1.0, 0.3)
    last = out.path[-1]
    assert (last.x, last.y, last.theta) == (GOAL.x, GOAL.y, GOAL.theta)
    assert out.status.num_waypoints == len(out.path) >= 3  # around the wall
    length = sum(math.hypot(b.x - a.x, b.y - a.y) for a, b in itertools.pairwise(out.path))
    assert math.isclose(out.status.path_length_m, length, rel_tol=1e-6)
    assert out.status.t == 5.5 and all(p.t == 5.5 for p in out.path)
    assert out.status.replans == 0


def test_no_map_then_plans_on_first_map() -> None:
    s = session()
    s.on_slam_pose(Pose2D(0.5, 1.0), now_s=0.0)
    out = s.on_request(GOAL, now_s=0.0)
    assert out.status.result == PlanCode.NO_MAP and out.path == []
    later = s.on_map(room_grid(), now_s=0.5)
    assert later is not None and later.status.result == PlanCode.PLANNED
    assert later.status.replans == 0  # waiting for the map was not a plan


def test_goal_outside_map() -> None:
    s = session()
    s.on_map(room_grid(), now_s=0.0)
    s.on_slam_pose(Pose2D(0.5, 1.0), now_s=0.0)
    out = s.on_request(Pose2D(12.0, 1.0), now_s=0.0)
    assert out.status.result == PlanCode.GOAL_OUTSIDE_MAP and out.path == []
    assert "outside the map" in out.status.message


def test_goal_in_wall_is_adjusted() -> None:
    s = session()
    s.on_map(room_grid(), now_s=0.0)
    s.on_slam_pose(Pose2D(0.5, 1.0), now_s=0.0)
    out = s.on_request(Pose2D(2.02, 1.0, 0.5), now_s=0.0)
    assert out.status.result == PlanCode.GOAL_ADJUSTED
    assert abs(out.path[-1].x - 2.02) <= 0.15 and out.path[-1].theta == 0.5


def test_same_goal_replans_and_new_goal_resets() -> None:
    s = session()
    s.on_map(room_grid(), now_s=0.0)
    s.on_slam_pose(Pose2D(0.5, 1.0), now_s=0.0)
    s.on_request(GOAL, now_s=0.0)
    s.on_slam_pose(Pose2D(1.0, 1.9), now_s=1.0)
    again = s.on_request(Pose2D(GOAL.x, GOAL.y, GOAL.theta, t=9.0), now_s=1.0)
    assert again.status.replans == 1
    assert (again.path[0].x, again.path[0].y) == (1.0, 1.9)
    other = s.on_request(Pose2D(3.5, 0.5), now_s=1.5)
    assert other.status.replans == 0


def test_blocked_path_replans_on_new_map_and_clear_path_does_not() -> None:
    s = session()
    s.on_map(room_grid(), now_s=0.0)
    s.on_slam_pose(Pose2D(0.5, 1.0), now_s=0.0)
    first = s.on_request(GOAL, now_s=0.0)
    assert s.on_map(room_grid(), now_s=1.0) is None  # nothing changed along the path
    went_top = first.path[1].y > 1.0
    blocked = room_grid()
    if went_top:
        blocked.cells[32:, 40] = 127
    else:
        blocked.cells[:8, 40] = 127
    out = s.on_map(blocked, now_s=2.0)
    assert out is not None and out.status.result == PlanCode.PLANNED
    assert out.status.replans == 1 and "blocked" in out.status.message
    assert (out.path[1].y > 1.0) != went_top


def test_no_path_stops_and_retries_on_next_map() -> None:
    s = session()
    closed = room_grid()
    closed.cells[:, 40] = 127
    s.on_map(closed, now_s=0.0)
    s.on_slam_pose(Pose2D(0.5, 1.0), now_s=0.0)
    out = s.on_request(GOAL, now_s=0.0)
    assert out.status.result == PlanCode.NO_PATH and out.path == []
    retry = s.on_map(room_grid(), now_s=1.0)
    assert retry is not None and retry.status.result == PlanCode.PLANNED


def test_cancel_with_non_finite_goal() -> None:
    s = session()
    s.on_map(room_grid(), now_s=0.0)
    s.on_slam_pose(Pose2D(0.5, 1.0), now_s=0.0)
    s.on_request(GOAL, now_s=0.0)
    out = s.on_request(Pose2D(math.nan, math.nan, math.nan), now_s=0.5)
    assert out.status.result == PlanCode.IDLE and out.path == []
    assert s.on_map(room_grid(), now_s=1.0) is None


def test_odometry_carries_a_stale_slam_pose_forward() -> None:
    s = session()
    s.on_map(room_grid(), now_s=0.0)
    s.on_odometry(Pose2D(10.0, 5.0, math.pi / 2), now_s=0.0)  # odometry frame != map frame
    s.on_slam_pose(Pose2D(0.5, 1.0, 0.0), now_s=0.0)
    s.on_odometry(Pose2D(10.0, 5.3, math.pi / 2), now_s=10.0)  # 0.3 m forward since
    found = s.current_pose(now_s=10.0)
    assert found is not None and found[1] == "slam + odometry"
    assert math.isclose(found[0].x, 0.8, abs_tol=1e-9) and math.isclose(found[0].y, 1.0)
    out = s.on_request(GOAL, now_s=10.0)
    assert "slam + odometry" in out.status.message
    assert math.isclose(out.path[0].x, 0.8, abs_tol=1e-9)
    s.on_slam_pose(Pose2D(0.7, 1.0), now_s=10.5)
    assert s.current_pose(now_s=11.0) == (Pose2D(0.7, 1.0), "slam")


def test_odometry_before_any_slam_pose() -> None:
    s = session()
    s.on_odometry(Pose2D(0.6, 1.2), now_s=0.0)
    assert s.current_pose(now_s=1.0) == (Pose2D(0.6, 1.2), "odometry")
    assert s.current_pose(now_s=10.0) is None


def test_non_finite_poses_are_refused() -> None:
    s = session()
    s.on_slam_pose(Pose2D(0.5, 1.0), now_s=0.0)
    with pytest.raises(ValueError, match="non-finite"):
        s.on_slam_pose(Pose2D(math.nan, 1.0), now_s=0.1)
    with pytest.raises(ValueError, match="non-finite"):
        s.on_odometry(Pose2D(0.0, math.inf), now_s=0.1)
    assert s.current_pose(now_s=0.2) == (Pose2D(0.5, 1.0), "slam")


def test_a_slam_pose_jump_replans_from_the_corrected_pose_on_the_next_map() -> None:
    s = session()
    s.on_map(room_grid(), now_s=0.0)
    s.on_odometry(Pose2D(0.0, 0.0), now_s=0.0)
    s.on_slam_pose(Pose2D(0.5, 1.0), now_s=0.0)
    s.on_request(GOAL, now_s=0.0)
    s.on_odometry(Pose2D(0.1, 0.0), now_s=0.5)  # 0.1 m on, and SLAM agrees: no jump
    s.on_slam_pose(Pose2D(0.6, 1.0), now_s=0.5)
    assert s.on_map(room_grid(), now_s=1.0) is None
    # a loop closure: SLAM puts the robot 0.5 m from where odometry carried it
    s.on_odometry(Pose2D(0.2, 0.0), now_s=1.5)
    s.on_slam_pose(Pose2D(0.7, 0.5), now_s=1.5)
    assert s.pose_jumps == 1
    out = s.on_map(room_grid(), now_s=2.0)  # the old path is still clear in it: replans anyway
    assert out is not None and "pose jumped" in out.status.message
    assert (out.path[0].x, out.path[0].y) == (0.7, 0.5)
    assert s.on_map(room_grid(), now_s=3.0) is None, "once"


def test_a_late_slam_pose_while_turning_is_no_jump() -> None:
    # SLAM poses come a scan late, and later on a busy machine: compared with the odometry of
    # their own time, a turn at 1.8 rad/s is no jump
    s = session()
    s.on_map(room_grid(), now_s=0.0)
    for i in range(90):
        t = 0.02 * i
        s.on_odometry(Pose2D(0.0, 0.0, 1.8 * t, t), now_s=t)
        if i % 6 == 5 and t > 0.4:  # a SLAM pose for 0.05 or 0.35 s ago, at the true heading
            lag = 0.05 if i % 12 == 5 else 0.35
            s.on_slam_pose(Pose2D(0.5, 1.0, 1.8 * (t - lag), t - lag), now_s=t)
    assert s.pose_jumps == 0


def test_the_same_map_again_keeps_its_c_space_and_a_changed_one_gets_a_new_one() -> None:
    s = session()
    s.set_map(room_grid(t=1.0))
    space = s.space
    s.set_map(room_grid(t=2.0))  # SLAM sent the same cells again (robot standing still)
    assert s.space is space and s.grid is not None and s.grid.t == 2.0
    moved = room_grid(t=3.0)
    moved = OccupancyGrid(moved.cells, 0.05, 0.0, CELL_M, 3.0)  # same cells, shifted origin
    s.set_map(moved)
    assert s.space is not space and s.space is not None and s.space.origin_x_m == 0.05
    changed = room_grid(t=4.0)
    changed.cells[20, 10] = 127
    space = s.space
    s.set_map(changed)
    assert s.space is not space and s.space is not None and s.space.blocked[20, 10]
