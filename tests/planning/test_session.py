"""The planner node's rules without LCM: plan, replan on blocked maps, same-goal replans, fails."""

from __future__ import annotations

import itertools
import math
import tracemalloc

import numpy as np
import pytest

from botlab.codes import PlanCode
from botlab.types import OccupancyGrid, Pose2D
from server.planning.config import PlannerConfig
from server.planning.cspace import CSpace, compute_cspace
from server.planning.planner import plan_beyond_map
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


def test_goal_beyond_a_closed_room_has_no_path_and_past_the_limit_is_refused() -> None:
    s = session()
    s.on_map(room_grid(), now_s=0.0)
    s.on_slam_pose(Pose2D(0.5, 1.0), now_s=0.0)
    out = s.on_request(Pose2D(12.0, 1.0), now_s=0.0)
    assert out.status.result == PlanCode.NO_PATH and out.path == []
    far = s.on_request(Pose2D(4.0 + 50.5, 1.0), now_s=0.0)
    assert far.status.result == PlanCode.GOAL_OUTSIDE_MAP and far.path == []
    assert "50.5 m beyond the known map (x 0.00..4.00 m" in far.status.message
    assert "up to 50.0 m beyond it (max_goal_beyond_m)" in far.status.message


def open_room_grid() -> OccupancyGrid:
    """`room_grid` with a door in its right wall."""
    grid = room_grid()
    grid.cells[16:24, -1] = -127
    return grid


@pytest.mark.parametrize("beyond_m", [8.0, 45.0])
def test_goal_beyond_the_map_is_planned_through_unknown_space(beyond_m: float) -> None:
    s = PlannerSession(cfg=PlannerConfig(inflation_radius_m=0.08, max_plan_cells=200_000))
    s.on_map(open_room_grid(), now_s=0.0)
    s.on_slam_pose(Pose2D(0.5, 1.0), now_s=0.0)
    goal = Pose2D(4.0 + beyond_m, 0.5)
    out = s.on_request(goal, now_s=0.0)
    assert out.status.result == PlanCode.PLANNED, out.status.message
    assert f"{beyond_m:.1f} m beyond the known map" in out.status.message
    assert math.dist((out.path[-1].x, out.path[-1].y), (goal.x, goal.y)) < 1e-6
    xy = np.array([(p.x, p.y) for p in out.path])
    # through the door: the path leaves the room at x = 4 m between its door posts
    crossing = np.flatnonzero((xy[:-1, 0] < 4.0) & (xy[1:, 0] >= 4.0))
    assert len(crossing) == 1
    i = int(crossing[0])
    y_at = np.interp(4.0, xy[i : i + 2, 0], xy[i : i + 2, 1])
    assert 0.8 < y_at < 1.2
    # the bounded search merged cells for the larger area (200 000 cells at most)
    assert ("searched at" in out.status.message) == (beyond_m > 10)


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
    s.on_slam_pose(Pose2D(1.01, 1.86), now_s=1.0)
    again = s.on_request(Pose2D(GOAL.x, GOAL.y, GOAL.theta, t=9.0), now_s=1.0)
    assert again.status.replans == 1
    assert (again.path[0].x, again.path[0].y) == (1.01, 1.86)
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


def test_the_same_map_again_keeps_its_c_space_and_a_changed_one_updates_it() -> None:
    s = session()
    s.set_map(room_grid(t=1.0))
    space = s.space
    s.set_map(room_grid(t=2.0))  # SLAM sent the same cells again (robot standing still)
    assert s.space is space and s.grid is not None and s.grid.t == 2.0
    changed = room_grid(t=3.0)
    changed.cells[20, 10] = 127  # a new obstacle
    x_m, y_m = (10 + 0.5) * CELL_M, (20 + 0.5) * CELL_M
    assert s.space is not None and not blocked_at(s.space, x_m, y_m)
    s.set_map(changed)
    assert s.space is not None and blocked_at(s.space, x_m, y_m)


def blocked_at(space: CSpace, x_m: float, y_m: float) -> bool:
    """Whether the C-space blocks the map-frame point (x_m, y_m)."""
    row = int((y_m - space.origin_y_m) / space.cell_size_m)
    col = int((x_m - space.origin_x_m) / space.cell_size_m)
    return bool(space.blocked[row, col])


def test_a_search_far_beyond_the_map_is_bounded_in_memory() -> None:
    """To (40, 30) m from a 4 x 2 m room at 2.5 cm: 1640 x 1240 cells at full size (20 MB of
    C-space); with `max_plan_cells` 40 000 the search runs on about that many merged cells."""
    cfg = PlannerConfig(inflation_radius_m=0.08, max_plan_cells=40_000)
    room = room_grid()
    cells = np.repeat(np.repeat(room.cells, 2, axis=0), 2, axis=1)
    cells[:, -2:] = -127  # no east wall
    space = compute_cspace(OccupancyGrid(cells, 0.0, 0.0, CELL_M / 2), cfg)
    tracemalloc.start()
    try:
        result, factor = plan_beyond_map(space, (0.0, 0.0, 4.0, 2.0), (3.5, 1.0), (40.0, 30.0), cfg)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert factor >= 7 and peak < 3_000_000
    assert math.dist(tuple(result.waypoints_xy_m[-1]), (40.0, 30.0)) < 1e-6


# --- route commitment ---


def two_way_grid() -> OccupancyGrid:
    """A 10 x 4 m hall with a wall across its middle (x = 5 m), open 0.6 m at both ends: two
    routes of equal length from (1, 2) to (9, 2), over the top and under the bottom."""
    cells = np.full((80, 200), -127, dtype=np.int8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = 127
    cells[12:68, 100] = 127
    return OccupancyGrid(cells, 0.0, 0.0, CELL_M)


FAR_GOAL = Pose2D(9.0, 2.0, 0.0)


def went_over(path: list[Pose2D]) -> bool:
    """True if the path passes the middle wall above it."""
    xy = np.array([(p.x, p.y) for p in path])
    i = int(np.flatnonzero((xy[:-1, 0] < 5.0) & (xy[1:, 0] >= 5.0))[0])
    return float(np.interp(5.0, xy[i : i + 2, 0], xy[i : i + 2, 1])) > 2.0


def fresh_route_over(pose: Pose2D) -> bool:
    """Which way a planner with no route to keep goes from `pose`."""
    s = session()
    s.on_map(two_way_grid(), now_s=0.0)
    s.on_slam_pose(pose, now_s=0.0)
    return went_over(s.on_request(FAR_GOAL, now_s=0.0).path)


def test_two_near_equal_routes_no_switching_back_and_forth() -> None:
    s = session()
    s.on_map(two_way_grid(), now_s=0.0)
    s.on_slam_pose(Pose2D(1.0, 2.0), now_s=0.0)
    first = s.on_request(FAR_GOAL, now_s=0.0)
    over = went_over(first.path)
    # The robot wanders a little to either side and guidance asks again each time (strayed):
    # a fresh plan from half of these poses goes the other way, the committed route does not.
    flips = 0
    for k in range(8):
        dy = (-0.12 if over else 0.12) * (1 if k % 2 == 0 else -1)
        pose = Pose2D(1.2 + 0.2 * k, 2.0 + dy)
        flips += fresh_route_over(pose) != over
        s.on_slam_pose(pose, now_s=1.0 + k)
        out = s.on_request(FAR_GOAL, now_s=1.0 + k)
        assert out.status.result == PlanCode.PLANNED
        assert went_over(out.path) == over, k
        assert (out.path[0].x, out.path[0].y) == (pose.x, pose.y)
        assert "kept the route followed" in out.status.message
        assert out.status.replans == k + 1
    assert flips >= 4  # the test means something: without commitment it would switch
    assert s.routes_kept == 8 and s.routes_switched == 0


def test_a_clearly_shorter_route_replaces_the_followed_one() -> None:
    s = session()
    s.on_map(two_way_grid(), now_s=0.0)
    s.on_slam_pose(Pose2D(1.0, 2.0), now_s=0.0)
    over = went_over(s.on_request(FAR_GOAL, now_s=0.0).path)
    # Pushed far to the other side (2 m back to the route): the other way is > 1 m shorter.
    pose = Pose2D(2.0, 0.4 if over else 3.6)
    s.on_slam_pose(pose, now_s=1.0)
    out = s.on_request(FAR_GOAL, now_s=1.0)
    assert went_over(out.path) != over
    assert "kept" not in out.status.message and s.routes_switched == 1


def test_a_route_blocked_mid_way_is_replaced_at_once() -> None:
    s = session()
    s.on_map(two_way_grid(), now_s=0.0)
    s.on_slam_pose(Pose2D(1.0, 2.0), now_s=0.0)
    over = went_over(s.on_request(FAR_GOAL, now_s=0.0).path)
    s.on_slam_pose(Pose2D(2.0, 2.0), now_s=1.0)
    assert went_over(s.on_request(FAR_GOAL, now_s=1.0).path) == over  # committed
    blocked = two_way_grid()
    if over:
        blocked.cells[68:, 100] = 127
    else:
        blocked.cells[:12, 100] = 127
    out = s.on_map(blocked, now_s=1.5)  # the first map that shows it: replanned in this call
    assert out is not None and out.status.result == PlanCode.PLANNED
    assert "blocked" in out.status.message and "kept" not in out.status.message
    assert went_over(out.path) != over
    assert (out.path[0].x, out.path[0].y) == (2.0, 2.0)


# --- known free space over unknown space ---


def test_at_equal_length_the_route_through_known_space_wins() -> None:
    for unknown_side in ("over", "under"):
        grid = two_way_grid()
        rows = slice(41, 79) if unknown_side == "over" else slice(1, 39)
        grid.cells[rows, 60:140] = 0  # unknown around one of the two ways
        grid.cells[12:68, 100] = 127
        s = session()
        s.on_map(grid, now_s=0.0)
        s.on_slam_pose(Pose2D(1.0, 2.0), now_s=0.0)
        out = s.on_request(FAR_GOAL, now_s=0.0)
        assert went_over(out.path) == (unknown_side == "under"), unknown_side


def test_a_goal_in_unknown_space_is_approached_through_known_space() -> None:
    """Known free strip along y = 1 m, unknown above it; the goal 2 m up at its far end: the
    route follows the strip and leaves it near the goal, not at once in a straight line."""
    cells = np.zeros((120, 220), dtype=np.int8)  # 11 x 6 m, all unknown
    cells[10:30, 0:200] = -127  # known free: y 0.5..1.5 m, x 0..10 m
    grid = OccupancyGrid(cells, 0.0, 0.0, CELL_M)
    goal = Pose2D(9.0, 3.5, 0.0)
    entries = {}
    for weight in (0.0, PlannerConfig().unknown_weight):
        s = PlannerSession(cfg=PlannerConfig(inflation_radius_m=0.08, unknown_weight=weight))
        s.on_map(grid, now_s=0.0)
        s.on_slam_pose(Pose2D(0.5, 1.0), now_s=0.0)
        out = s.on_request(goal, now_s=0.0)
        assert out.status.result == PlanCode.PLANNED
        xy = np.array([(p.x, p.y) for p in out.path])
        dense = np.concatenate(
            [np.linspace(a, b, 50, endpoint=False) for a, b in itertools.pairwise(xy)]
        )
        entries[weight] = float(dense[np.flatnonzero(dense[:, 1] > 1.5)[0], 0])
    assert entries[0.0] < 3.0, entries  # no cost: the straight line (it leaves at x = 2.2 m)
    assert entries[PlannerConfig().unknown_weight] > 6.0, entries  # along the strip first
