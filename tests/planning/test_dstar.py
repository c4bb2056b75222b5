"""D* Lite (`server.planning.dstar`) against a full A* (`astar.plan`) on maps that change."""

from __future__ import annotations

import itertools
import math
import os

import numpy as np
import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st

from botlab.types import OccupancyGrid
from server.planning.astar import PlanningError, plan
from server.planning.config import PlannerConfig
from server.planning.cspace import CellWindow, CSpace, compute_cspace, update_cspace
from server.planning.dstar import DStarLite
from server.planning.frames import grid_to_world

CELL_M = 0.05
CFG = PlannerConfig(inflation_radius_m=0.05, clearance_distance_m=0.15, clearance_weight=1.0)
VALUES = np.array([127, -127, -127, 0], dtype=np.int8)  # wall, free (twice as likely), unknown


def random_cells(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    cells = rng.choice(VALUES, size=shape, p=[0.12, 0.5, 0.2, 0.18])
    return np.asarray(cells, dtype=np.int8)


def free_cell(rng: np.random.Generator, space: CSpace) -> tuple[int, int]:
    free = np.argwhere(~space.blocked)
    r, c = free[int(rng.integers(0, len(free)))]
    return int(r), int(c)


def path_cost(space: CSpace, cells: np.ndarray) -> float:
    """The cost of a cell path under astar's rules, checking every step is allowed."""
    total = 0.0
    for (r0, c0), (r1, c1) in itertools.pairwise(cells):
        dr, dc = int(r1 - r0), int(c1 - c0)
        assert max(abs(dr), abs(dc)) == 1
        assert not space.blocked[r1, c1]
        if dr and dc:
            assert not space.blocked[r0 + dr, c0] and not space.blocked[r0, c0 + dc]
        total += math.hypot(dr, dc) * (1.0 + float(space.penalty[r1, c1]))
    return total


def same_answer(
    dstar: DStarLite,
    space: CSpace,
    start: tuple[float, float],
    goal: tuple[float, float],
    cfg: PlannerConfig,
    changed: list[CellWindow] | None,
) -> None:
    try:
        full = plan(space, start, goal, cfg)
    except PlanningError as exc:
        with pytest.raises(type(exc)):
            dstar.plan(space, start, goal, cfg, changed)
        return
    result = dstar.plan(space, start, goal, cfg, changed)
    assert result.cost == pytest.approx(full.cost, rel=1e-9)
    assert (result.start_cell, result.goal_cell) == (full.start_cell, full.goal_cell)
    assert result.goal_adjusted == full.goal_adjusted
    assert tuple(result.cells[0]) == result.start_cell
    assert tuple(result.cells[-1]) == result.goal_cell
    assert path_cost(space, result.cells) == pytest.approx(result.cost, rel=1e-9)


SEED = int(os.environ.get("FUZZ_SEED", "20"))
"""Hypothesis's seed (fuzz in the suite is seeded: `FUZZ_SEED=N` draws other cases)."""
KNOWN_MISMATCHES = [(3295674905, 0.3), (3629566569, 0.3)]
"""Cases (seed, unknown_weight) where D* Lite's path costs more than A*'s: about 1 in 1000
random cases, all with the unknown cost on. In one the C-space changed beyond the told windows
plus the keep-away reach (comparing the whole array fixes it); the other is not explained. The
node plans with A*, not D* Lite (docs/planning.md)."""


@seed(SEED)
@settings(max_examples=60, deadline=None, database=None)
@given(case=st.integers(0, 2**32 - 1), unknown_weight=st.sampled_from([0.0, 0.3]))
def test_same_costs_as_full_astar_after_random_changes(case: int, unknown_weight: float) -> None:
    """Walls appear and vanish, unknown cells become known, the start moves: after every
    change D* Lite's path costs what a full A* search's does (or both fail alike)."""
    same_costs_after_random_changes(case, unknown_weight)


@pytest.mark.xfail(strict=True, reason="D* Lite's known mismatches (KNOWN_MISMATCHES)")
@pytest.mark.parametrize(("case", "unknown_weight"), KNOWN_MISMATCHES)
def test_known_mismatches_of_d_star_lite(case: int, unknown_weight: float) -> None:
    same_costs_after_random_changes(case, unknown_weight)


def same_costs_after_random_changes(case: int, unknown_weight: float) -> None:
    rng = np.random.default_rng(case)
    cfg = PlannerConfig(
        inflation_radius_m=0.05,
        clearance_distance_m=0.15,
        clearance_weight=1.0,
        unknown_weight=unknown_weight,
    )
    h, w = 24, 32
    cells = random_cells(rng, (h, w))
    space = compute_cspace(OccupancyGrid(cells, 0.0, 0.0, CELL_M), cfg)
    dstar = DStarLite()
    goal = grid_to_world(space, *free_cell(rng, space))
    start = free_cell(rng, space)
    same_answer(dstar, space, grid_to_world(space, *start), goal, cfg, None)
    for _ in range(10):
        windows: list[CellWindow] = []
        for _ in range(int(rng.integers(1, 4))):
            r0, c0 = int(rng.integers(0, h)), int(rng.integers(0, w))
            r1, c1 = min(h, r0 + int(rng.integers(1, 7))), min(w, c0 + int(rng.integers(1, 7)))
            cells[r0:r1, c0:c1] = random_cells(rng, (r1 - r0, c1 - c0))
            windows.append((r0, c0, r1, c1))
        space = update_cspace(space, cells, windows, cfg)
        # the robot moves a cell or two (or jumps, now and then)
        if rng.random() < 0.2:
            start = free_cell(rng, space)
        else:
            start = (
                int(np.clip(start[0] + rng.integers(-2, 3), 0, h - 1)),
                int(np.clip(start[1] + rng.integers(-2, 3), 0, w - 1)),
            )
        same_answer(dstar, space, grid_to_world(space, *start), goal, cfg, windows)
    assert dstar.searches + dstar.fallbacks == 11


def test_reuses_the_search_and_restarts_on_a_new_goal_or_unknown_changes() -> None:
    rng = np.random.default_rng(5)
    cells = np.full((40, 60), -127, dtype=np.int8)
    cells[rng.random(cells.shape) < 0.03] = 127
    cells[:, 45:] = 0  # unknown on the far side
    space = compute_cspace(OccupancyGrid(cells, 0.0, 0.0, CELL_M), CFG)
    start, goal = grid_to_world(space, 2, 2), grid_to_world(space, 37, 57)
    dstar = DStarLite()
    first = dstar.plan(space, start, goal, CFG, None)
    assert (dstar.restarts, dstar.searches) == (1, 1)
    # nothing changed and the start did not move: nothing to settle again
    again = dstar.plan(space, start, goal, CFG, [])
    assert again.cost == first.cost and again.expansions == 0
    # the unknown side becomes known free: a few cells settle again, far fewer than at first
    cells[:, 45:50] = -127
    space = update_cspace(space, cells, [(0, 45, 40, 50)], CFG)
    moved = grid_to_world(space, 3, 3)
    after = dstar.plan(space, moved, goal, CFG, [(0, 45, 40, 50)])
    assert dstar.restarts == 1
    assert after.cost == pytest.approx(plan(space, moved, goal, CFG).cost, rel=1e-9)
    assert 0 < after.expansions < first.expansions
    # a new goal, or changes it is not told about: start afresh
    dstar.plan(space, moved, grid_to_world(space, 30, 10), CFG, [])
    dstar.plan(space, moved, grid_to_world(space, 30, 10), CFG, None)
    assert dstar.restarts == 3


def test_blocked_or_unreachable_goal_answered_as_astar_does() -> None:
    cells = np.full((30, 40), -127, dtype=np.int8)
    cells[:, 20] = 127  # a wall across: the right half is out of reach
    space = compute_cspace(OccupancyGrid(cells, 0.0, 0.0, CELL_M), CFG)
    dstar = DStarLite()
    start = grid_to_world(space, 15, 5)
    for goal in (grid_to_world(space, 15, 30), grid_to_world(space, 15, 20)):
        same_answer(dstar, space, start, goal, CFG, None)
    assert dstar.fallbacks == 2
