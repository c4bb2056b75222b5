"""world_to_grid / grid_to_world: row 0 = lowest y, column = x, cell centres, round trips."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from botlab.types import OccupancyGrid
from server.planning.frames import (
    cells_to_world,
    grid_to_world,
    in_bounds,
    world_in_bounds,
    world_to_cells,
    world_to_grid,
)

GRID = OccupancyGrid(np.zeros((40, 60), dtype=np.int8), -1.5, 2.0, 0.05)


def test_row_is_y_and_column_is_x() -> None:
    # a point just above and right of the origin corner is cell (0, 0); +x moves the column
    assert world_to_grid(GRID, -1.49, 2.01) == (0, 0)
    assert world_to_grid(GRID, -1.49 + 0.05 * 7, 2.01) == (0, 7)
    assert world_to_grid(GRID, -1.49, 2.01 + 0.05 * 3) == (3, 0)
    assert grid_to_world(GRID, 0, 0) == (-1.475, 2.025)


@given(st.integers(0, 39), st.integers(0, 59))
def test_cell_centre_round_trip(row: int, col: int) -> None:
    assert world_to_grid(GRID, *grid_to_world(GRID, row, col)) == (row, col)


@given(st.floats(-1.5, 1.49), st.floats(2.0, 3.99))
def test_point_round_trip_within_half_cell(x: float, y: float) -> None:
    row, col = world_to_grid(GRID, x, y)
    assert in_bounds(GRID, row, col)
    cx, cy = grid_to_world(GRID, row, col)
    assert abs(cx - x) <= 0.025 + 1e-9 and abs(cy - y) <= 0.025 + 1e-9


def test_vectorised_equals_scalar() -> None:
    rng = np.random.default_rng(3)
    xy = np.column_stack([rng.uniform(-2, 2, 200), rng.uniform(1.5, 4.5, 200)])
    cells = world_to_cells(GRID, xy)
    assert [tuple(c) for c in cells.tolist()] == [world_to_grid(GRID, x, y) for x, y in xy]
    back = cells_to_world(GRID, cells)
    assert np.allclose(back, [grid_to_world(GRID, r, c) for r, c in cells.tolist()])


def test_bounds() -> None:
    assert world_in_bounds(GRID, 0.0, 3.0)
    assert not world_in_bounds(GRID, -1.51, 3.0)
    assert not world_in_bounds(GRID, 0.0, 4.0)  # the far edge belongs to the next, missing cell
    assert not world_in_bounds(GRID, float("nan"), 3.0)
