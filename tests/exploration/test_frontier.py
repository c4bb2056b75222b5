"""Frontier detection on hand-made log-odds grids (-127 free, 0 unknown, +127 wall)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab.types import OccupancyGrid, Pose2D
from server.exploration.frontier import (
    FrontierConfig,
    find_frontiers,
    frontier_mask,
    known_free_fraction,
    reachable_steps,
)
from server.planning.config import PlannerConfig
from server.planning.cspace import compute_cspace

FREE, UNKNOWN, WALL = -127, 0, 127
CELL_M = 0.05
PLANNER = PlannerConfig()
CFG = FrontierConfig()


def make_grid(cells: np.ndarray) -> OccupancyGrid:
    return OccupancyGrid(cells.astype(np.int8), 0.0, 0.0, CELL_M)


def room(width: int = 40, height: int = 40) -> np.ndarray:
    """A walled room, all known free."""
    cells = np.full((height, width), FREE, dtype=np.int8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = WALL
    return cells


def xy(row: int, col: int) -> tuple[float, float]:
    return ((col + 0.5) * CELL_M, (row + 0.5) * CELL_M)


def test_known_room_has_no_frontier() -> None:
    grid = make_grid(room())
    assert not frontier_mask(grid, PLANNER).any()
    assert find_frontiers(grid, xy(20, 20), PLANNER, CFG) == []


def test_half_known_room_has_one_frontier_on_the_boundary() -> None:
    cells = room()
    cells[1:-1, 25:-1] = UNKNOWN
    grid = make_grid(cells)
    mask = frontier_mask(grid, PLANNER)
    _, cols = np.nonzero(mask)
    assert set(cols.tolist()) == {24}  # the free column touching the unknown
    frontiers = find_frontiers(grid, xy(20, 5), PLANNER, CFG)
    assert len(frontiers) == 1
    f = frontiers[0]
    standable = mask & ~compute_cspace(grid, PLANNER).blocked
    assert f.size_cells == int(standable.sum()) >= 34  # 38 less the ends in the wall margin
    gx, gy = f.goal_xy_m
    assert gx == pytest.approx(xy(0, 24)[0])
    assert 0.5 < gy < 1.5
    assert f.distance_m == pytest.approx(19 * CELL_M, abs=2 * CELL_M)


def test_holes_between_rays_are_not_frontiers() -> None:
    cells = room()
    cells[20:22, 20:22] = UNKNOWN  # a speck no ray hit, in seen space
    grid = make_grid(cells)
    assert frontier_mask(grid, PLANNER).any()
    assert frontier_mask(grid, PLANNER, min_unknown_cells=CFG.min_unknown_cells).sum() == 0
    assert find_frontiers(grid, xy(5, 5), PLANNER, CFG) == []


def test_narrow_openings_are_ignored() -> None:
    cells = room(60, 40)
    cells[:, 30] = WALL
    cells[1:-1, 31:-1] = UNKNOWN  # unexplored half, seen through a doorway
    cells[18:25, 30] = FREE  # 7 cells wide: its middle 3 are outside the wall margin
    grid = make_grid(cells)
    standable = frontier_mask(grid, PLANNER) & ~compute_cspace(grid, PLANNER).blocked
    n = int(standable.sum())
    assert 0 < n < 8
    assert len(find_frontiers(grid, xy(20, 10), PLANNER, FrontierConfig(min_cells=n + 1))) == 0
    assert len(find_frontiers(grid, xy(20, 10), PLANNER, FrontierConfig(min_cells=n))) == 1


def test_frontier_behind_a_wall_is_unreachable() -> None:
    cells = room(60, 40)
    cells[:, 30] = WALL  # splits the room; the right part has an unknown patch
    cells[10:30, 45:55] = UNKNOWN
    grid = make_grid(cells)
    assert frontier_mask(grid, PLANNER)[:, 31:].any()
    assert find_frontiers(grid, xy(20, 10), PLANNER, CFG) == []
    assert len(find_frontiers(grid, xy(20, 40), PLANNER, CFG)) == 1


def test_nearer_frontier_ranks_first_and_exclusion_skips() -> None:
    cells = room(80, 30)
    cells[10:20, 5:10] = UNKNOWN  # near the robot at column 20
    cells[10:20, 65:70] = UNKNOWN  # far
    grid = make_grid(cells)
    robot = xy(15, 20)
    frontiers = find_frontiers(grid, robot, PLANNER, CFG)
    assert len(frontiers) == 2
    assert frontiers[0].goal_xy_m[0] < 0.6 < 3.0 < frontiers[1].goal_xy_m[0]
    assert frontiers[0].cost < frontiers[1].cost
    skipped = find_frontiers(grid, robot, PLANNER, CFG, exclude_xy_m=[frontiers[0].goal_xy_m])
    assert [f.goal_xy_m for f in skipped] == [frontiers[1].goal_xy_m]


def test_unknown_specks_along_walls_make_no_frontier() -> None:
    cells = room(60, 40)
    cells[1:3, 20:30] = UNKNOWN  # unknown strip hugging the bottom wall: all in the margin
    grid = make_grid(cells)
    planner = PlannerConfig(inflation_radius_m=0.2)
    space = compute_cspace(grid, planner)
    mask = frontier_mask(grid, planner)
    assert mask.any()
    assert space.blocked[mask].all()
    assert find_frontiers(grid, xy(20, 25), planner, CFG, space=space) == []


def test_bfs_does_not_cut_corners() -> None:
    cells = room(10, 10)
    cells[1:9, 5] = WALL
    cells[5, 1:9] = WALL
    cells[5, 5] = WALL
    grid = make_grid(cells)
    space = compute_cspace(grid, PlannerConfig(inflation_radius_m=0.0, clearance_weight=0.0))
    steps = reachable_steps(space, np.asarray(grid.cells) < 0, xy(2, 2), 0.1)
    assert steps is not None
    assert steps[2, 2] == 0
    assert steps[7, 7] == -1  # the other quadrant is sealed
    assert steps[4, 4] == 2  # diagonal moves count one step


def test_coverage_counts_known_free_world_cells() -> None:
    world_free = np.zeros((10, 10), dtype=bool)
    world_free[2:8, 2:8] = True  # 36 free cells
    frame = make_grid(np.zeros((10, 10)))
    cells = np.zeros((20, 20), dtype=np.int8)  # finer map, 0.025 m cells
    cells[4:16, 4:10] = FREE  # the left half of the free square
    slam = OccupancyGrid(cells, 0.0, 0.0, 0.025)
    assert known_free_fraction(slam, world_free, frame, PLANNER) == pytest.approx(0.5)
    walled = slam.cells.copy()
    walled[4:16, 10:16] = WALL  # seen, but drawn as wall
    thick = OccupancyGrid(walled, 0.0, 0.0, 0.025)
    assert known_free_fraction(thick, world_free, frame, PLANNER) == pytest.approx(0.5)
    assert known_free_fraction(thick, world_free, frame, PLANNER, observed=True) == 1.0
    shifted = OccupancyGrid(cells, 10.0, 10.0, 0.025)  # off the map: nothing known
    assert known_free_fraction(shifted, world_free, frame, PLANNER) == 0.0
    # the world's origin lies at map (10, 10): shifted back, all as before
    back = Pose2D(10.0, 10.0, 0.0)
    assert known_free_fraction(shifted, world_free, frame, PLANNER, map_from_world=back) == 0.5
    # a map frame turned 90° from the world: world (x, y) is map (-y, x); the known half
    # (world x < 0.25 m) is map y < 0.25 m
    turned_cells = np.zeros((20, 20), dtype=np.int8)
    turned_cells[4:10, 4:16] = FREE
    turned = OccupancyGrid(turned_cells, -0.5, 0.0, 0.025)
    quarter = Pose2D(0.0, 0.0, math.pi / 2)
    assert known_free_fraction(turned, world_free, frame, PLANNER, map_from_world=quarter) == 0.5
