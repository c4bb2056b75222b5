"""The one place world coordinates become grid cells and back.

Convention (the MBot's, and `botlab.types.OccupancyGrid`'s): ``cells[row, col]``, row 0 is the
lowest y, column is x; cell ``(row, col)`` covers
``[origin_x + col * s, origin_x + (col + 1) * s) x [origin_y + row * s, origin_y + (row + 1) * s)``
and its centre is half a cell further. Every planner, follower and overlay must use these
functions instead of doing the arithmetic itself.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
import numpy.typing as npt

Cell = tuple[int, int]
"""A grid cell as (row, col)."""


class GridFrame(Protocol):
    """Anything placed on the map like an `OccupancyGrid` (the grid itself, a `CSpace`)."""

    @property
    def origin_x_m(self) -> float: ...
    @property
    def origin_y_m(self) -> float: ...
    @property
    def cell_size_m(self) -> float: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...


def world_to_grid(frame: GridFrame, x_m: float, y_m: float) -> Cell:
    """The cell that contains a world point (it may lie outside the grid; see `in_bounds`).

    Args:
        frame: The grid's placement.
        x_m: World x, m.
        y_m: World y, m.

    Returns:
        (row, col) of the containing cell.
    """
    col = math.floor((x_m - frame.origin_x_m) / frame.cell_size_m)
    row = math.floor((y_m - frame.origin_y_m) / frame.cell_size_m)
    return int(row), int(col)


def grid_to_world(frame: GridFrame, row: int, col: int) -> tuple[float, float]:
    """The world point (x_m, y_m) at the centre of cell (row, col)."""
    return (
        frame.origin_x_m + (col + 0.5) * frame.cell_size_m,
        frame.origin_y_m + (row + 0.5) * frame.cell_size_m,
    )


def in_bounds(frame: GridFrame, row: int, col: int) -> bool:
    """True if (row, col) is a cell of the grid."""
    return 0 <= row < frame.height and 0 <= col < frame.width


def world_in_bounds(frame: GridFrame, x_m: float, y_m: float) -> bool:
    """True if the world point lies on the grid (and is finite)."""
    if not (math.isfinite(x_m) and math.isfinite(y_m)):
        return False
    return in_bounds(frame, *world_to_grid(frame, x_m, y_m))


def cells_to_world(frame: GridFrame, cells: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    """Vectorised `grid_to_world`.

    Args:
        frame: The grid's placement.
        cells: (N, 2) integer (row, col).

    Returns:
        (N, 2) world (x_m, y_m) of the cell centres.
    """
    rc = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
    xy = np.empty_like(rc)
    xy[:, 0] = frame.origin_x_m + (rc[:, 1] + 0.5) * frame.cell_size_m
    xy[:, 1] = frame.origin_y_m + (rc[:, 0] + 0.5) * frame.cell_size_m
    return xy


def world_to_cells(frame: GridFrame, xy_m: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
    """Vectorised `world_to_grid`.

    Args:
        frame: The grid's placement.
        xy_m: (N, 2) world (x_m, y_m).

    Returns:
        (N, 2) integer (row, col) of the containing cells.
    """
    xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    rc = np.empty(xy.shape, dtype=np.int64)
    rc[:, 0] = np.floor((xy[:, 1] - frame.origin_y_m) / frame.cell_size_m)
    rc[:, 1] = np.floor((xy[:, 0] - frame.origin_x_m) / frame.cell_size_m)
    return rc
