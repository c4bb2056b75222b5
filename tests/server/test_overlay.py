"""The C-space overlay: rings around a wall, and incremental updates equal to full ones."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from botlab.types import OccupancyGrid
from server.planning import cspace
from server.station.overlay import CSpaceOverlay, CSpaceParams, cspace_cells

PARAMS = CSpaceParams(occupied_logodds=10, radius_m=0.1, clearance_m=0.2)


def test_rings_around_one_wall_cell() -> None:
    cells = np.full((21, 21), -50, dtype=np.int8)
    cells[10, 10] = 100
    overlay = cspace_cells(OccupancyGrid(cells, 0, 0, 0.05), PARAMS)
    rows, cols = np.mgrid[0:21, 0:21]
    dist_m = np.hypot(rows - 10, cols - 10) * 0.05
    np.testing.assert_array_equal(overlay == 1, dist_m <= 0.1 + 1e-9)
    np.testing.assert_array_equal(overlay == 2, (dist_m > 0.1 + 1e-9) & (dist_m < 0.2 - 1e-9))
    empty = cspace_cells(OccupancyGrid(np.zeros((5, 5), np.int8), 0, 0, 0.05), PARAMS)
    assert not empty.any()


def test_incremental_updates_equal_full_recomputation() -> None:
    rng = np.random.default_rng(3)
    cells = np.where(rng.random((120, 150)) < 0.02, 100, -40).astype(np.int8)
    inc = CSpaceOverlay(PARAMS)
    for step in range(25):
        r, c = rng.integers(0, 120), rng.integers(0, 150)
        h, w = rng.integers(1, 30, size=2)
        patch = cells[r : r + h, c : c + w]
        patch[...] = np.where(rng.random(patch.shape) < 0.3, 100, -40)
        grid = OccupancyGrid(cells.copy(), -1.0, -1.0, 0.05, float(step))
        np.testing.assert_array_equal(inc.update(grid), cspace_cells(grid, PARAMS))
    moved = OccupancyGrid(cells.copy(), 0.0, -1.0, 0.05)  # a new origin: full recomputation
    np.testing.assert_array_equal(inc.update(moved), cspace_cells(moved, PARAMS))


@pytest.mark.parametrize(
    ("cell_m", "radius_m", "clearance_m"),
    [(0.05, 0.1, 0.2), (0.025, 0.1, 0.2), (0.05, 0.0, 0.07), (0.03, 0.17, 0.17), (0.1, 0.5, 0.0)],
)
def test_the_rings_are_those_of_exact_distances(
    cell_m: float, radius_m: float, clearance_m: float
) -> None:
    rng = np.random.default_rng(8)
    params = CSpaceParams(occupied_logodds=10, radius_m=radius_m, clearance_m=clearance_m)
    for density in (0.001, 0.02, 0.3):
        walls = rng.random((97, 131)) < density
        walls[rng.integers(0, 97), rng.integers(0, 131)] = True
        cells = np.where(walls, 100, -40).astype(np.int8)
        sq_m2 = cspace.squared_distance_cells(walls) * cell_m**2  # the planner's transform
        expected = np.zeros(walls.shape, np.uint8)
        expected[sq_m2 < clearance_m**2] = 2
        expected[sq_m2 <= radius_m**2 + 1e-12] = 1
        got = cspace_cells(OccupancyGrid(cells, 0.0, 0.0, cell_m), params)
        np.testing.assert_array_equal(got, expected)


def test_the_overlay_loads_neither_numba_nor_scipy_into_the_server() -> None:
    probe = (
        "import sys, numpy as np\n"
        "import server.app\n"
        "from botlab.types import OccupancyGrid\n"
        "from server.station.overlay import CSpaceOverlay, CSpaceParams\n"
        "cells = np.full((40, 40), -50, np.int8); cells[20, 20] = 100\n"
        "params = CSpaceParams(occupied_logodds=10, radius_m=0.1, clearance_m=0.2)\n"
        "assert CSpaceOverlay(params).update(OccupancyGrid(cells, 0, 0, 0.05)).any()\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'numba', 'llvmlite', 'scipy'}))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"
