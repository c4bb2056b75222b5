"""MapSpace: the C-space updated tile by tile equals the one computed from scratch."""

from __future__ import annotations

import numpy as np
import pytest

from botlab.maptiles import CellRect
from botlab.messages import MapTiles
from botlab.types import OccupancyGrid
from server.planning.config import PlannerConfig
from server.planning.cspace import compute_cspace
from server.planning.mapspace import MapSpace

SIDE = 16
CELL_M = 0.05


def tiles(keys: list[tuple[int, int]], cells: np.ndarray, generation: int = 1) -> MapTiles:
    return MapTiles(
        generation=generation,
        cleared=generation == 1,
        tile_count=len(keys),
        origin_x_m=0.0,
        origin_y_m=0.0,
        cell_size_m=CELL_M,
        tile_x=np.array([k[0] for k in keys], dtype=np.int32),
        tile_y=np.array([k[1] for k in keys], dtype=np.int32),
        cells=cells.astype(np.int8).reshape(len(keys), SIDE, SIDE),
    )


def random_tile(rng: np.random.Generator) -> np.ndarray:
    tile = np.full((SIDE, SIDE), -100, dtype=np.int8)
    tile[rng.random((SIDE, SIDE)) < 0.08] = 120
    tile[rng.random((SIDE, SIDE)) < 0.05] = 0
    return tile


@pytest.mark.parametrize("unknown_as_free", [True, False])
def test_tiles_growing_in_every_direction_keep_the_cspace_exact(unknown_as_free: bool) -> None:
    cfg = PlannerConfig(
        inflation_radius_m=0.12, clearance_distance_m=0.3, unknown_as_free=unknown_as_free
    )
    rng = np.random.default_rng(3)
    maps = MapSpace(cfg)
    maps.mosaic.chunk_cells = 32  # small chunks: the array is reallocated as the map grows
    walk = [(0, 0), (1, 0), (1, 1), (-1, 1), (-2, 0), (-2, -3), (0, -3), (4, 2), (1, 0)]
    grown = 0
    for k, key in enumerate(walk):
        before = maps.mosaic.cells.shape
        assert maps.apply_tiles(tiles([key], random_tile(rng)), now_s=float(k))
        grown += maps.mosaic.cells.shape != before
        assert maps.space is not None and maps.grid is not None
        fresh = compute_cspace(maps.grid, cfg)
        np.testing.assert_array_equal(maps.space.blocked, fresh.blocked)
        np.testing.assert_array_equal(maps.space.unknown, fresh.unknown)
        np.testing.assert_allclose(maps.space.penalty, fresh.penalty, atol=1e-5)
        reach = cfg.clearance_distance_m
        near = fresh.clearance_m <= reach
        np.testing.assert_allclose(maps.space.clearance_m[near], fresh.clearance_m[near], atol=1e-5)
        assert np.all(maps.space.clearance_m[~near] > reach)
        assert maps.space.origin_x_m == pytest.approx(fresh.origin_x_m)
    assert grown >= 3
    # the unknown margin is one or two chunks beyond the tiles, however often the map grew
    tiles_h, tiles_w = 6 * SIDE, 7 * SIDE  # rows -3 ... 2, columns -2 ... 4
    assert maps.mosaic.cells.shape <= (tiles_h + 4 * 32, tiles_w + 4 * 32)


def test_a_whole_map_only_fills_in_while_tiles_come_and_is_the_map_when_alone() -> None:
    maps = MapSpace(PlannerConfig())
    wall = np.full((SIDE, SIDE), 120, dtype=np.int8)
    maps.apply_tiles(tiles([(0, 0)], wall), now_s=0.0)
    older = OccupancyGrid(np.full((SIDE, SIDE), -100, dtype=np.int8), 0.0, 0.0, CELL_M)
    assert not maps.apply_grid(older, now_s=1.0)  # tiles are live: the tile held stays
    held = maps.mosaic.known_grid()
    assert held is not None and held.cells.max() == 120
    assert maps.apply_grid(older, now_s=1.0 + maps.tiles_timeout_s + 1.0)  # tiles stopped
    held = maps.mosaic.known_grid()
    assert held is not None and held.cells.max() == -100


@pytest.mark.parametrize("far", [[(0, 0), (2**30, 0)], [(-(2**31), 2**31 - 1)]])
def test_tiles_far_off_are_refused_and_the_map_held_stays(far: list[tuple[int, int]]) -> None:
    maps = MapSpace(PlannerConfig())
    wall = np.full((SIDE, SIDE), 120, dtype=np.int8)
    maps.apply_tiles(tiles([(0, 0)], wall), now_s=0.0)
    before, shape = maps.mosaic.known_grid(), maps.mosaic.cells.shape
    with pytest.raises(ValueError, match="max_cells"):
        maps.apply_tiles(tiles(far, np.stack([wall] * len(far))), now_s=1.0)
    after = maps.mosaic.known_grid()
    assert before is not None and after is not None
    np.testing.assert_array_equal(after.cells, before.cells)
    assert maps.mosaic.cells.shape == shape


def test_the_first_tiles_after_whole_maps_keep_the_rest_of_the_map() -> None:
    """A planner started late: SLAM_MAP (the whole known extent, its corner on the tiles'
    lattice but not a tile corner) then one message of tiles: the map is all of it at once."""
    maps = MapSpace(PlannerConfig())
    cells = np.full((3 * SIDE, 3 * SIDE), -100, dtype=np.int8)
    cells[:, 0] = 120
    corner = -SIDE * CELL_M + 5 * CELL_M  # 5 cells into tile -1
    maps.apply_grid(OccupancyGrid(cells, corner, corner, CELL_M), now_s=0.0)
    wall = np.full((SIDE, SIDE), 120, dtype=np.int8)
    maps.apply_tiles(tiles([(0, 0)], wall), now_s=1.0)
    held = maps.mosaic.known_bounds_m()
    assert held == pytest.approx(
        (corner, corner, corner + 3 * SIDE * CELL_M, corner + 3 * SIDE * CELL_M)
    )
    grid = maps.mosaic.known_grid()
    assert grid is not None
    at = maps.mosaic.crop(CellRect(SIDE, SIDE, SIDE, SIDE))  # a tile only the SLAM_MAP held
    np.testing.assert_array_equal(at.cells, cells[SIDE - 5 : 2 * SIDE - 5, SIDE - 5 : 2 * SIDE - 5])
    mine = maps.mosaic.crop(CellRect(0, 0, SIDE, SIDE))
    assert (mine.cells == 120).all()  # the tile sent is newer than the map
    assert maps.space is not None and maps.grid is not None
    np.testing.assert_array_equal(maps.space.blocked, compute_cspace(maps.grid, maps.cfg).blocked)
