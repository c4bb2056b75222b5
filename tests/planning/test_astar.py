"""A*: optimal against an independent Dijkstra, start/goal fixes, components, simplification."""

from __future__ import annotations

import itertools
import math
import os
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import assume, given, seed, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from botlab.types import OccupancyGrid
from server.planning import astar
from server.planning.astar import (
    GoalOccupied,
    GoalOutsideMap,
    NoPathFound,
    PlanningError,
    StartOccupied,
    StartOutsideMap,
    line_of_sight,
    path_is_clear,
    plan,
)
from server.planning.config import PRESETS, SEED, PlannerConfig
from server.planning.cspace import CSpace, compute_cspace, update_cspace
from server.planning.frames import grid_to_world
from server.planning.planner import get_planner, plan_on_map
from server.planning.synthetic import as_grid, cluttered_cells, maze_cells

CELL_M = 0.05


def reference_costs(
    space: CSpace, start: tuple[int, int], diagonal: float = math.sqrt(2.0)
) -> np.ndarray:
    """Dijkstra on the explicit 8-connected graph (no corner cutting), (H, W) costs."""
    h, w = space.blocked.shape
    free = ~space.blocked
    rows, cols, weights = [], [], []
    idx = np.arange(h * w).reshape(h, w)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr == dc == 0:
                continue
            for r in range(h):
                for c in range(w):
                    vr, vc = r + dr, c + dc
                    if not (0 <= vr < h and 0 <= vc < w) or not (free[r, c] and free[vr, vc]):
                        continue
                    if dr and dc and not (free[r + dr, c] and free[r, c + dc]):
                        continue
                    rows.append(idx[r, c])
                    cols.append(idx[vr, vc])
                    step = diagonal if dr and dc else 1.0
                    weights.append(step * (1.0 + float(space.penalty[vr, vc])))
    graph = coo_matrix((weights, (rows, cols)), shape=(h * w, h * w)).tocsr()
    return np.asarray(dijkstra(graph, indices=idx[start])).reshape(h, w)


def random_grid(seed: int) -> OccupancyGrid:
    rng = np.random.default_rng(seed)
    h, w = rng.integers(15, 35, 2)
    cells = np.where(rng.random((h, w)) < rng.uniform(0.02, 0.12), 127, -127).astype(np.int8)
    return OccupancyGrid(cells, 0.0, 0.0, CELL_M)


def check_cell_path(space: CSpace, cells: np.ndarray) -> float:
    """Assert the path is 8-connected, free, corner-safe; return its cost."""
    cost = 0.0
    assert not space.blocked[tuple(cells[0])]
    for (r0, c0), (r1, c1) in itertools.pairwise(cells):
        dr, dc = r1 - r0, c1 - c0
        assert max(abs(dr), abs(dc)) == 1
        assert not space.blocked[r1, c1]
        if dr and dc:
            assert not space.blocked[r0 + dr, c0] and not space.blocked[r0, c0 + dc]
        cost += (math.sqrt(2.0) if dr and dc else 1.0) * (1.0 + float(space.penalty[r1, c1]))
    return cost


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize(
    ("heuristic", "jump_points"),
    [("octile", True), ("octile", False), ("euclidean", False), ("chebyshev", False)],
)
def test_optimal_against_dijkstra(seed: int, heuristic: str, jump_points: bool) -> None:
    """Even seeds have no keep-away cost (jump point search unless switched off), odd ones do."""
    grid = random_grid(seed)
    weight = 0.0 if seed % 2 == 0 else 2.5
    cfg = PlannerConfig(
        jump_points=jump_points,
        inflation_radius_m=0.05,
        clearance_distance_m=0.2,
        clearance_weight=weight,
        heuristic=heuristic,  # type: ignore[arg-type]
        start_search_radius_m=0.0,
        goal_search_radius_m=0.0,
        simplify=False,
    )
    space = compute_cspace(grid, cfg)
    free = np.argwhere(~space.blocked)
    rng = np.random.default_rng(100 + seed)
    start = tuple(int(v) for v in free[rng.integers(len(free))])
    costs = reference_costs(space, start)
    reachable = np.argwhere(np.isfinite(costs))
    unreachable = np.argwhere(np.isinf(costs) & ~space.blocked)
    for goal in reachable[rng.integers(len(reachable), size=6)]:
        result = plan(space, grid_to_world(space, *start), grid_to_world(space, *goal), cfg)
        assert result.cost == pytest.approx(costs[tuple(goal)], rel=1e-6, abs=1e-9)
        assert check_cell_path(space, result.cells) == pytest.approx(result.cost, rel=1e-9)
        assert tuple(result.cells[0]) == start and tuple(result.cells[-1]) == tuple(goal)
    for goal in unreachable[:3]:
        with pytest.raises(NoPathFound):
            plan(space, grid_to_world(space, *start), grid_to_world(space, *goal), cfg)


@pytest.mark.parametrize("seed", range(4))
def test_seed_preset_is_optimal_for_uniform_costs(seed: int) -> None:
    """The seed's A* (every move 1, Chebyshev) against Dijkstra with diagonal steps of 1."""
    grid = random_grid(seed)
    cfg = replace(
        SEED, inflation_radius_m=0.05, start_search_radius_m=0.0, goal_search_radius_m=0.0,
        simplify=False,
    )  # fmt: skip
    space = compute_cspace(grid, cfg)
    free = np.argwhere(~space.blocked)
    rng = np.random.default_rng(200 + seed)
    start = tuple(int(v) for v in free[rng.integers(len(free))])
    costs = reference_costs(space, start, diagonal=1.0)
    reachable = np.argwhere(np.isfinite(costs))
    for goal in reachable[rng.integers(len(reachable), size=6)]:
        result = plan(space, grid_to_world(space, *start), grid_to_world(space, *goal), cfg)
        assert result.cost == pytest.approx(costs[tuple(goal)], rel=1e-9, abs=1e-9)
        assert len(result.cells) - 1 == pytest.approx(result.cost)  # one per move


def test_seed_preset_needs_chebyshev() -> None:
    with pytest.raises(ValueError, match="chebyshev"):
        replace(SEED, heuristic="octile")
    assert PRESETS["seed"] is SEED and PRESETS["default"] == PlannerConfig()


def test_true_step_costs_and_straight_line_after_simplification() -> None:
    cells = np.full((60, 60), -127, dtype=np.int8)
    space = compute_cspace(OccupancyGrid(cells, 0.0, 0.0, CELL_M), PlannerConfig())
    start, goal = (0.025, 0.025), (2.975, 1.475)  # 59 columns, 29 rows apart
    dense = plan(space, start, goal, PlannerConfig(simplify=False))
    assert dense.cost == pytest.approx(29 * math.sqrt(2.0) + 30, rel=1e-9)
    assert dense.length_m == pytest.approx(dense.cost * CELL_M, rel=1e-9)
    simple = plan(space, start, goal, PlannerConfig())
    assert len(simple.waypoints_xy_m) == 2
    assert simple.length_m == pytest.approx(math.hypot(2.95, 1.45), rel=1e-9)


def corridor_grid() -> OccupancyGrid:
    """Two rooms joined by a door, walls one cell thick."""
    cells = np.full((40, 80), -127, dtype=np.int8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = 127
    cells[:, 40] = 127
    cells[18:22, 40] = -127
    return OccupancyGrid(cells, 0.0, 0.0, CELL_M)


CFG = PlannerConfig(inflation_radius_m=0.05, clearance_distance_m=0.2, clearance_weight=1.0)


def test_start_inside_obstacle_moves_to_nearest_free_cell() -> None:
    space = compute_cspace(corridor_grid(), CFG)
    start_xy = grid_to_world(space, 10, 41)  # in the inflated wall
    assert space.blocked[10, 41]
    result = plan(space, start_xy, grid_to_world(space, 30, 70), CFG)
    assert result.start_adjusted and result.start_cell == (10, 42)
    assert tuple(result.cells[0]) == (10, 42)
    with pytest.raises(StartOccupied):
        plan(space, start_xy, grid_to_world(space, 30, 70), PlannerConfig(start_search_radius_m=0))


def test_goal_inside_obstacle_moves_or_fails_clearly() -> None:
    space = compute_cspace(corridor_grid(), CFG)
    goal_xy = grid_to_world(space, 30, 39)
    result = plan(space, grid_to_world(space, 10, 70), goal_xy, CFG)
    assert result.goal_adjusted and result.goal_cell == (30, 38)  # nearest free cell
    assert not result.start_adjusted
    closed = corridor_grid()
    closed.cells[18:22, 40] = 127
    walled = compute_cspace(closed, CFG)
    result = plan(walled, grid_to_world(space, 10, 70), goal_xy, CFG)
    assert result.goal_adjusted and result.goal_cell == (30, 42)  # nearest reachable cell
    with pytest.raises(GoalOccupied, match="inside an obstacle"):
        plan(space, grid_to_world(space, 10, 70), goal_xy, PlannerConfig(goal_search_radius_m=0))


def test_unreachable_goal_answered_from_components_without_search(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    grid = corridor_grid()
    grid.cells[18:22, 40] = 127  # close the door
    space = compute_cspace(grid, CFG)
    assert space.labels.max() >= 2  # components known (as after the first plan on a map)

    def no_search(*_args: object) -> None:
        raise AssertionError("searched although the components say no path")

    monkeypatch.setattr(astar, "_search", no_search)
    monkeypatch.setattr(astar.jps, "search", no_search)
    with pytest.raises(NoPathFound, match="not connected"):
        plan(space, grid_to_world(space, 10, 10), grid_to_world(space, 30, 70), CFG)


def test_unreachable_goal_on_a_fresh_cspace_same_answers_as_with_components() -> None:
    """A map update resets the components: `plan` then searches before labelling (with a
    bounded search); the answers must be those the components give."""
    grid = corridor_grid()
    grid.cells[18:22, 40] = 127  # close the door
    cold = compute_cspace(grid, CFG)
    start = grid_to_world(cold, 10, 10)
    with pytest.raises(NoPathFound, match="not connected"):
        plan(cold, start, grid_to_world(cold, 30, 70), CFG)
    assert cold.labels_ready  # labelled when the search did not get there
    # a goal just behind the closed door moves to the nearest reachable cell, as with labels
    door_goal = grid_to_world(cold, 20, 43)
    fresh, labelled = compute_cspace(grid, CFG), compute_cspace(grid, CFG)
    assert labelled.labels.max() >= 2
    a, b = plan(fresh, start, door_goal, CFG), plan(labelled, start, door_goal, CFG)
    assert a.goal_adjusted and b.goal_adjusted
    assert a.goal_cell == b.goal_cell and a.cost == pytest.approx(b.cost, rel=1e-9)
    # a reachable goal: the same path as with the components, and they are not computed
    fresh = compute_cspace(grid, CFG)
    here = grid_to_world(cold, 30, 30)
    a, b = plan(fresh, start, here, CFG), plan(labelled, start, here, CFG)
    assert not fresh.labels_ready
    assert a.cost == pytest.approx(b.cost, rel=1e-9) and not a.goal_adjusted


def test_outside_map_is_a_typed_error() -> None:
    space = compute_cspace(corridor_grid(), CFG)
    with pytest.raises(GoalOutsideMap, match="outside the map"):
        plan(space, (0.5, 0.5), (10.0, 0.5), CFG)
    with pytest.raises(StartOutsideMap):
        plan(space, (-1.0, 0.5), (0.5, 0.5), CFG)
    with pytest.raises(ValueError, match="finite"):
        plan(space, (0.5, 0.5), (math.nan, 0.5), CFG)


@pytest.mark.parametrize("seed", range(4))
def test_simplified_path_is_collision_free_and_keeps_clearance(seed: int) -> None:
    grid = as_grid(cluttered_cells(120, 40, 8, seed), CELL_M)
    cfg = PlannerConfig(inflation_radius_m=0.1, clearance_distance_m=0.3, clearance_weight=2.0)
    space = compute_cspace(grid, cfg)
    biggest = np.argmax(np.bincount(space.labels.ravel())[1:]) + 1
    cells = np.argwhere(space.labels == biggest)
    start = grid_to_world(space, *cells[np.argmin(cells.sum(axis=1))])
    goal = grid_to_world(space, *cells[np.argmax(cells.sum(axis=1))])
    result = plan(space, start, goal, cfg)
    assert len(result.waypoint_cells) < len(result.cells) / 3
    assert path_is_clear(space, result.waypoint_cells)
    assert np.allclose(result.waypoints_xy_m[0], start)
    assert np.allclose(result.waypoints_xy_m[-1], goal)
    worst = float(space.penalty[tuple(result.cells.T)].max())
    for a, b in zip(result.waypoint_cells[:-1], result.waypoint_cells[1:], strict=True):
        assert line_of_sight(space, tuple(a), tuple(b), max_penalty=worst + 1e-6)
    assert result.length_m <= result.cost * CELL_M + 1e-9


def test_maze_world_crossing() -> None:
    world_module = pytest.importorskip("bot.world", reason="bot.world not available")
    grid = world_module.load_world("maze").to_occupancy_grid()
    space = compute_cspace(grid, PlannerConfig())
    start = (0.225, 0.225)
    far = np.argwhere(~space.blocked)
    goal = grid_to_world(space, *far[np.argmax(far.sum(axis=1))])
    result = plan(space, start, goal, PlannerConfig())
    assert path_is_clear(space, result.waypoint_cells)
    assert not space.blocked[tuple(result.cells.T)].any()


def test_line_of_sight_blocks_corner_cutting() -> None:
    cells = np.full((5, 5), -127, dtype=np.int8)
    cells[1, 2] = 127
    space = compute_cspace(
        OccupancyGrid(cells, 0.0, 0.0, CELL_M), PlannerConfig(inflation_radius_m=0.0)
    )
    assert not line_of_sight(space, (2, 1), (0, 3))  # passes the wall's corner exactly
    assert not line_of_sight(space, (1, 1), (1, 3))
    assert line_of_sight(space, (2, 0), (2, 4))


def test_dynamic_thresholding_relaxes_faint_walls() -> None:
    grid = corridor_grid()
    grid.cells[18:22, 40] = 30  # a faint, doubtful wall in the door
    strict = PlannerConfig(inflation_radius_m=0.05)
    with pytest.raises(NoPathFound):
        plan_on_map(grid, (0.5, 0.5), (3.5, 1.5), strict)
    relaxed = PlannerConfig(inflation_radius_m=0.05, dynamic_thresholding=True)
    result, space = plan_on_map(grid, (0.5, 0.5), (3.5, 1.5), relaxed)
    assert result.occupied_threshold == space.occupied_threshold == 40


def test_planner_registry() -> None:
    assert get_planner("astar").name == "astar"
    with pytest.raises(ValueError, match="unknown planner"):
        get_planner("dstar")


def test_maze_far_corners_paths_are_valid() -> None:
    grid = as_grid(maze_cells(8, 12, 2, seed=4), CELL_M)
    cfg = PlannerConfig(inflation_radius_m=0.1)
    space = compute_cspace(grid, cfg)
    n = grid.height
    result = plan(space, grid_to_world(space, 4, 4), grid_to_world(space, n - 5, n - 5), cfg)
    check_cell_path(space, result.cells)
    assert path_is_clear(space, result.waypoint_cells)


def test_start_and_goal_in_one_cell() -> None:
    space = compute_cspace(corridor_grid(), CFG)
    result = plan(space, (1.01, 1.01), (1.04, 1.03), CFG)
    assert len(result.cells) == 1
    assert np.allclose(result.waypoints_xy_m, [(1.01, 1.01), (1.04, 1.03)])
    assert result.length_m == pytest.approx(math.hypot(0.03, 0.02))


def test_unknown_blocked_goal_in_unknown_space_is_named() -> None:
    grid = corridor_grid()
    grid.cells[:, 50:79] = 0  # unexplored east of the door
    cautious = PlannerConfig(inflation_radius_m=0.05, unknown_as_free=False)
    space = compute_cspace(grid, cautious)
    with pytest.raises(GoalOccupied, match="unknown space"):
        plan(space, (0.5, 0.5), (3.5, 1.0), cautious)
    optimistic = PlannerConfig(inflation_radius_m=0.05)
    result = plan(compute_cspace(grid, optimistic), (0.5, 0.5), (3.5, 1.0), optimistic)
    assert not result.goal_adjusted


def test_heap_key_scale_coarsens_only_when_needed() -> None:
    from server.planning.jps import key_scale

    assert key_scale(802 * 802, 20, 1.0) == 2.0**20
    assert key_scale(802 * 802, 20, 1e6) < 2.0**20
    with pytest.raises(ValueError, match="too large"):
        key_scale(1 << 40, 41, 1e6)


@pytest.mark.parametrize("seed", range(8))
def test_goal_deep_in_unknown_space_stays_optimal_with_fewer_expansions(seed: int) -> None:
    """The unknown-space cost in the heuristic (`goal_ball`): same optimal cost as Dijkstra,
    fewer cells expanded than the plain octile heuristic."""
    rng = np.random.default_rng(seed)
    h, w = 40, 60
    cells = np.where(rng.random((h, w)) < 0.06, 127, -127).astype(np.int8)
    rr, cc = np.mgrid[0:h, 0:w]
    gr, gc = int(rng.integers(12, 28)), int(rng.integers(42, 52))
    radius = float(rng.uniform(8.0, 14.0))
    cells[gr - 2 : gr + 3, :] = -127  # a free band to the goal (wider than the inflation)
    cells[(rr - gr) ** 2 + (cc - gc) ** 2 < radius**2] = 0  # unknown around the goal
    cells[gr, gc] = 0
    grid = OccupancyGrid(cells, 0.0, 0.0, CELL_M)
    cfg = PlannerConfig(
        inflation_radius_m=0.05,
        clearance_distance_m=0.15,
        clearance_weight=1.0,
        unknown_weight=0.3,
        start_search_radius_m=0.0,
        goal_search_radius_m=0.0,
        simplify=False,
    )
    space = compute_cspace(grid, cfg)
    free = np.flatnonzero(~space.blocked[gr, :10])  # on the free band, 30+ cells from the goal
    start = (gr, int(free[rng.integers(len(free))]))
    goal = (gr, gc)
    costs = reference_costs(space, start)
    assert np.isfinite(costs[goal])
    ball = astar.goal_ball(space.blocked, space.penalty, gr, gc, 0.3 * (1 - 1e-6))
    assert ball >= radius - 2.0, "the unknown disc (less its inflated obstacles' reach)"
    result = plan(space, grid_to_world(space, *start), grid_to_world(space, *goal), cfg)
    assert result.cost == pytest.approx(costs[goal], rel=1e-6)
    assert check_cell_path(space, result.cells) == pytest.approx(result.cost, rel=1e-9)
    _, plain_cost, plain_expansions = astar._search(
        space.blocked,
        space.penalty,
        start[0] * w + start[1],
        gr * w + gc,
        0,
        1e-9,
        space.max_penalty,
        math.sqrt(2.0),
    )
    assert plain_cost == pytest.approx(result.cost, rel=1e-6)
    assert result.expansions < plain_expansions


@seed(int(os.environ.get("FUZZ_SEED", "20")))  # fuzz in the suite is seeded
@settings(max_examples=40, deadline=None, database=None)
@given(case=st.integers(0, 2**32 - 1))
def test_goal_ball_kept_through_map_updates_gives_the_fresh_costs(case: int) -> None:
    """The goal-ball radius found on a C-space is carried through `update_cspace` (shrunk
    where changed cells come nearer the goal) instead of searched again: plans on the updated
    C-space cost what plans on a C-space computed from scratch do, as unknown space around a
    goal becomes known (cheaper cells come nearer) and walls appear."""
    rng = np.random.default_rng(case)
    cfg = PlannerConfig(inflation_radius_m=0.05, clearance_distance_m=0.15, clearance_weight=1.0)
    cells = np.full((30, 40), -127, dtype=np.int8)
    cells[:, 20:] = 0  # the far half unknown, the goal deep in it
    cells[rng.random(cells.shape) < 0.02] = 127
    cells[:4, :4] = cells[-4:, -4:] = -127
    grid = OccupancyGrid(cells, 0.0, 0.0, CELL_M)
    space = compute_cspace(grid, cfg)
    start, goal = grid_to_world(space, 2, 2), grid_to_world(space, 27, 38)
    try:
        plan(space, start, goal, cfg)
    except NoPathFound:
        assume(False)
    assert space.ball_cache
    for _ in range(6):
        r0, c0 = int(rng.integers(0, 30)), int(rng.integers(15, 40))
        r1, c1 = min(30, r0 + int(rng.integers(2, 9))), min(40, c0 + int(rng.integers(2, 9)))
        cells[r0:r1, c0:c1] = np.where(rng.random((r1 - r0, c1 - c0)) < 0.1, 127, -127)
        space = update_cspace(space, cells, [(r0, c0, r1, c1)], cfg)
        fresh = compute_cspace(grid, cfg)
        try:
            expected = plan(fresh, start, goal, cfg).cost
        except PlanningError as exc:
            with pytest.raises(type(exc)):
                plan(space, start, goal, cfg)
            continue
        assert plan(space, start, goal, cfg).cost == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("seed", range(4))
def test_goal_ball_is_the_distance_to_the_nearest_cheap_free_cell(seed: int) -> None:
    """Near and far (past the 64 rings after which the search jumps to the box of the cheap
    cells) from any cheap free cell: the radius is the exact Euclidean distance to the nearest."""
    rng = np.random.default_rng(seed)
    n = 220
    penalty = np.full((n, n), 0.3, dtype=np.float32)
    blocked = rng.random((n, n)) < 0.05
    r0, c0 = int(rng.integers(0, 60)), int(rng.integers(0, 60))
    patch = (slice(r0, r0 + 30), slice(c0, c0 + 30))
    penalty[patch] = rng.choice(np.array([0.0, 0.1, 0.5], dtype=np.float32), size=(30, 30))
    weight = 0.3 * (1 - 1e-6)
    cheap = np.argwhere(~blocked & (penalty < weight))
    for gr, gc in ((r0 + 10, c0 + 40), (n - 1, n - 1), (int(rng.integers(0, n)), n - 5)):
        expected = float(np.min(np.hypot(cheap[:, 0] - gr, cheap[:, 1] - gc)))
        assert astar.goal_ball(blocked, penalty, gr, gc, weight) == pytest.approx(expected)
    assert astar.goal_ball(blocked, np.full((n, n), 0.3, np.float32), 5, 5, weight) == 2 * n
