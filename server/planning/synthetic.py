"""Synthetic SLAM-like maps for tests and benchmarks: perfect mazes and cluttered fields.

Cells follow the MBot log-odds convention: walls +127, free -127, unknown 0.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from botlab.types import OccupancyGrid

WALL = np.int8(127)
FREE = np.int8(-127)


def maze_cells(
    rooms: int, corridor_cells: int, wall_cells: int, seed: int, loops: float = 0.0
) -> npt.NDArray[np.int8]:
    """A maze (randomised depth-first search) drawn on a log-odds grid.

    Args:
        rooms: Maze rooms per side.
        corridor_cells: Corridor width, cells.
        wall_cells: Wall thickness, cells.
        seed: Random seed.
        loops: Fraction of the walls left between neighbouring rooms that are opened as well
            (0: a perfect maze, one way between any two rooms; more: loops, shorter crossings).

    Returns:
        (N, N) int8 with ``N = rooms * (corridor_cells + wall_cells) + wall_cells``; room
        (i, j) has its free square starting at row/col ``wall + i * pitch`` / ``wall + j * pitch``.
    """
    rng = np.random.default_rng(seed)
    pitch = corridor_cells + wall_cells
    n = rooms * pitch + wall_cells
    cells = np.full((n, n), WALL, dtype=np.int8)
    visited = np.zeros((rooms, rooms), dtype=bool)
    stack = [(0, 0)]
    visited[0, 0] = True

    def carve(i: int, j: int) -> None:
        r, c = wall_cells + i * pitch, wall_cells + j * pitch
        cells[r : r + corridor_cells, c : c + corridor_cells] = FREE

    carve(0, 0)
    while stack:
        i, j = stack[-1]
        options = [
            (i + di, j + dj)
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= i + di < rooms and 0 <= j + dj < rooms and not visited[i + di, j + dj]
        ]
        if not options:
            stack.pop()
            continue
        ni, nj = options[int(rng.integers(len(options)))]
        visited[ni, nj] = True
        carve(ni, nj)
        r0 = wall_cells + min(i, ni) * pitch
        c0 = wall_cells + min(j, nj) * pitch
        if ni != i:
            cells[r0 : r0 + pitch + corridor_cells, c0 : c0 + corridor_cells] = FREE
        else:
            cells[r0 : r0 + corridor_cells, c0 : c0 + pitch + corridor_cells] = FREE
        stack.append((ni, nj))
    for i in range(rooms):
        for j in range(rooms):
            r0, c0 = wall_cells + i * pitch, wall_cells + j * pitch
            if i + 1 < rooms and cells[r0 + corridor_cells, c0] == WALL and rng.random() < loops:
                cells[r0 : r0 + pitch + corridor_cells, c0 : c0 + corridor_cells] = FREE
            if j + 1 < rooms and cells[r0, c0 + corridor_cells] == WALL and rng.random() < loops:
                cells[r0 : r0 + corridor_cells, c0 : c0 + pitch + corridor_cells] = FREE
    return cells


def cluttered_cells(
    size: int, blobs: int, max_radius_cells: int, seed: int
) -> npt.NDArray[np.int8]:
    """A free square with random round and square obstacles and a border wall.

    Args:
        size: Side, cells.
        blobs: Number of obstacles.
        max_radius_cells: Largest obstacle half-size, cells.
        seed: Random seed.

    Returns:
        (size, size) int8; the 10 % margins at two opposite corners are kept free.
    """
    rng = np.random.default_rng(seed)
    cells = np.full((size, size), FREE, dtype=np.int8)
    rr, cc = np.ogrid[:size, :size]
    for _ in range(blobs):
        r, c = rng.integers(0, size, 2)
        rad = int(rng.integers(2, max_radius_cells + 1))
        if rng.random() < 0.5:
            cells[(rr - r) ** 2 + (cc - c) ** 2 <= rad * rad] = WALL
        else:
            cells[max(r - rad, 0) : r + rad, max(c - rad, 0) : c + rad] = WALL
    margin = size // 10
    cells[:margin, :margin] = FREE
    cells[-margin:, -margin:] = FREE
    cells[0, :] = cells[-1, :] = WALL
    cells[:, 0] = cells[:, -1] = WALL
    return cells


def as_grid(cells: npt.NDArray[np.int8], cell_size_m: float, t_s: float = 0.0) -> OccupancyGrid:
    """Wrap cells as an `OccupancyGrid` with its corner at the world origin."""
    return OccupancyGrid(cells, 0.0, 0.0, cell_size_m, t_s)
