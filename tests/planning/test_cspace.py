"""C-space: the distance-transform mask equals the seed's convolution; keep-away cost; unknowns."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from botlab.types import OccupancyGrid
from server.planning.config import PlannerConfig
from server.planning.cspace import (
    coarsen_cspace,
    compute_cspace,
    inflate_convolve,
    inflate_distance,
    pad_cspace,
    squared_distance_cells,
    wall_mask,
)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("radius_cells", [0.0, 1.0, 2.5, 3.6, 5.0])
def test_distance_transform_mask_equals_convolution(seed: int, radius_cells: float) -> None:
    rng = np.random.default_rng(seed)
    shape = tuple(rng.integers(20, 70, 2))
    walls = rng.random(shape) < rng.uniform(0.005, 0.1)
    fast = inflate_distance(walls, radius_cells)
    assert np.array_equal(fast, inflate_convolve(walls, radius_cells))
    assert fast[walls].all()


@pytest.mark.parametrize("density", [0.0, 0.001, 0.05, 0.5])
def test_squared_distances_match_scipy(density: float) -> None:
    rng = np.random.default_rng(11)
    walls = rng.random((57, 83)) < density
    ours = squared_distance_cells(walls)
    if walls.any():
        assert np.allclose(ours, ndimage.distance_transform_edt(~walls) ** 2)
    else:
        assert (ours >= 57**2 + 83**2).all()


def grid_of(cells: np.ndarray, cell_size_m: float = 0.05) -> OccupancyGrid:
    return OccupancyGrid(cells.astype(np.int8), 0.0, 0.0, cell_size_m)


def test_threshold_and_inflation_in_metres() -> None:
    cells = np.full((41, 41), -100, dtype=np.int8)
    cells[20, 20] = 50
    cells[5, 5] = 5  # faint evidence, below the default threshold of 8
    space = compute_cspace(grid_of(cells), PlannerConfig(inflation_radius_m=0.1))
    assert space.blocked[20, 20] and space.blocked[20, 22] and space.blocked[22, 20]
    assert not space.blocked[20, 23] and not space.blocked[22, 22]  # sqrt(8) * 0.05 > 0.1
    assert not space.blocked[5, 5]
    assert wall_mask(cells, 4)[5, 5]


def test_keep_away_cost_falls_with_distance_and_vanishes_far_away() -> None:
    cells = np.full((30, 60), -100, dtype=np.int8)
    cells[:, 0] = 127
    cfg = PlannerConfig(inflation_radius_m=0.1, clearance_distance_m=0.5, clearance_weight=3.0)
    space = compute_cspace(grid_of(cells), cfg)
    row = space.penalty[15]
    free = np.flatnonzero(~space.blocked[15])
    assert row[free[0]] > 0 and np.all(np.diff(row[free]) <= 0)
    assert np.all(row[11:] == 0)  # column 11 is 0.55 m from the wall
    assert np.allclose(space.clearance_m[15, :12], np.arange(12) * 0.05, atol=1e-6)
    flat = compute_cspace(grid_of(cells), PlannerConfig(clearance_weight=0.0))
    assert not flat.penalty.any()


def test_unknown_free_by_default_blocked_as_option() -> None:
    cells = np.full((20, 20), -100, dtype=np.int8)
    cells[:, 10:] = 0
    optimistic = compute_cspace(grid_of(cells), PlannerConfig())
    cautious = compute_cspace(grid_of(cells), PlannerConfig(unknown_as_free=False))
    assert optimistic.unknown[:, 10:].all() and not optimistic.unknown[:, :10].any()
    assert not optimistic.blocked.any()
    assert cautious.blocked[:, 10:].all() and not cautious.blocked[:, :10].any()


def test_components_separate_rooms() -> None:
    cells = np.full((20, 41), -100, dtype=np.int8)
    cells[:, 20] = 127
    space = compute_cspace(grid_of(cells), PlannerConfig(inflation_radius_m=0.05))
    assert space.labels[5, 2] != 0 and space.labels[5, 38] != 0
    assert space.labels[5, 2] != space.labels[5, 38]
    assert (space.labels[space.blocked] == 0).all()


def test_bad_cell_size_is_refused() -> None:
    with pytest.raises(ValueError, match="cell size"):
        compute_cspace(grid_of(np.zeros((3, 3)), 0.0), PlannerConfig())


@pytest.mark.parametrize("factor", [2, 3, 5])
@pytest.mark.parametrize("unknown_blocked", [False, True])
def test_coarsen_merges_blocks_as_any_max_min_all(factor: int, unknown_blocked: bool) -> None:
    """Each merged cell: blocked if any of its cells is, the largest penalty, the smallest
    clearance, unknown only if all are; cells past the edge count as unknown cells."""
    rng = np.random.default_rng(factor)
    h, w = 23, 31  # not multiples of the factor
    grid = OccupancyGrid(
        rng.choice(np.array([127, -127, -127, 0], dtype=np.int8), size=(h, w)), 0.0, 0.0, 0.05
    )
    cfg = PlannerConfig(inflation_radius_m=0.05)
    space = compute_cspace(grid, cfg)
    cost = 0.3
    merged = coarsen_cspace(space, factor, unknown_blocked=unknown_blocked, unknown_cost=cost)
    rows, cols = -(-h // factor), -(-w // factor)
    assert merged.blocked.shape == (rows, cols)
    assert merged.cell_size_m == pytest.approx(0.05 * factor)
    padded = pad_cspace(
        space,
        (0, 0),
        (rows * factor - h, cols * factor - w),
        unknown_blocked=unknown_blocked,
        unknown_cost=cost,
    )
    for i in range(rows):
        for j in range(cols):
            block = (slice(i * factor, (i + 1) * factor), slice(j * factor, (j + 1) * factor))
            assert merged.blocked[i, j] == padded.blocked[block].any()
            assert merged.penalty[i, j] == padded.penalty[block].max()
            assert merged.clearance_m[i, j] == padded.clearance_m[block].min()
            assert merged.unknown[i, j] == padded.unknown[block].all()
