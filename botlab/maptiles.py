"""A listener's copy of SLAM's growing map: tiles in (SLAM_MAP_TILES, or a whole SLAM_MAP), one
grid out, with the rectangles each message changed.

Pure (numpy): `TileMosaic.apply_tiles(MapTiles)` / `apply_grid(OccupancyGrid)` return a
`MosaicUpdate`; `grid()` is the map as one `OccupancyGrid`. The ground station's state, the
planner and the explorer each keep one.

Cells are counted in *frame cells*, from the frame origin (the corner of tile (0, 0)), so a
cell keeps its coordinates while the map grows in any direction. The dense array holding them
grows in chunks of `chunk_cells` with a chunk of unknown cells beyond the tiles held, so it is
reallocated seldom (`MosaicUpdate.grown`) and a goal or a frontier just past the known extent
is still on it.

Generations (`MapTiles.generation`): SLAM raises it when it re-renders the map from optimised
poses (a loop closure) or starts a new one. Tiles of the new generation replace the old ones as
they come; the old tiles are shown meanwhile and dropped once `tile_count` tiles of the new
generation are in (at once when the new generation is `cleared`, a new map). A generation lower
than the one held is a restarted SLAM node: everything is dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from botlab.messages import MapTiles
from botlab.types import OccupancyGrid

Cells = npt.NDArray[np.int8]
TileKey = tuple[int, int]

DEFAULT_TILE_CELLS = 32
"""Tile side for a map that comes only as whole grids (an MBot's SLAM_MAP), cells."""
MAX_CELLS = 64_000_000
"""Largest dense array a mosaic holds (64 MB: a 200 m square at 2.5 cm), cells: tiles far off
(a corrupt or hostile message) are refused rather than allocated."""
POSE_LIMIT_M = 50.0
"""Largest |x| or |y| of a pose SLAM is set to or resumes at (map frame, m). SLAM's map grows
to where the robot is: a map reaching out to it (100 m square and the lidar's range) stays well
within `MAX_CELLS` of every listener, where a pose set at x = 1e4 m asked SLAM for 321 GiB.
The ground station refuses a farther pose (422), SLAM drops one from the bus (counted) and does
not resume a checkpoint holding one."""


def pose_within_limit(x_m: float, y_m: float) -> bool:
    """Finite and within `POSE_LIMIT_M` of the map's origin in x and in y."""
    return all(math.isfinite(v) and abs(v) <= POSE_LIMIT_M for v in (x_m, y_m))


MAX_FRAME_M = 20 * POSE_LIMIT_M
"""Tiles farther than this from the frame's origin are refused, m (SLAM's poses stay within
`POSE_LIMIT_M`; a tile index of 2**31 - 1 is corrupt or hostile)."""
RESTART_BELIEVED = 3
"""Messages in a row in one other frame or of a lower generation (not going down), none
`cleared`, after which they are taken as a restarted SLAM whose first (cleared) message was
lost (SLAM sends tiles at 2 Hz): a corrupt or hostile message is dropped (counted by the bus) and
the map held stays."""
TILES_TIMEOUT_S = 5.0
"""Without SLAM_MAP_TILES for this long, a whole SLAM_MAP is the map again (wall time), s."""
FRAME_TOLERANCE = 1e-4
"""Relative difference of two cell sizes, or of an origin offset from whole cells, below which
they are the same (the wire carries float32)."""


def distance_beyond_m(bounds: tuple[float, float, float, float], x_m: float, y_m: float) -> float:
    """How far a point lies outside a box (x0, y0, x1, y1) (0 inside), m."""
    x0, y0, x1, y1 = bounds
    return math.hypot(max(x0 - x_m, 0.0, x_m - x1), max(y0 - y_m, 0.0, y_m - y1))


def known_bounds_m(grid: OccupancyGrid) -> tuple[float, float, float, float] | None:
    """(x0, y0, x1, y1) of a grid's known (not unknown, 0) cells, world m, or None if none."""
    known = np.asarray(grid.cells) != 0
    rows, cols = np.flatnonzero(known.any(axis=1)), np.flatnonzero(known.any(axis=0))
    if len(rows) == 0:
        return None
    c = grid.cell_size_m
    x0, y0 = grid.origin_x_m + int(cols[0]) * c, grid.origin_y_m + int(rows[0]) * c
    return (
        x0,
        y0,
        grid.origin_x_m + (int(cols[-1]) + 1) * c,
        grid.origin_y_m + (int(rows[-1]) + 1) * c,
    )


@dataclass(frozen=True)
class CellRect:
    """A rectangle of frame cells: columns x0 ... x0+w-1, rows y0 ... y0+h-1 (may be negative:
    the frame's origin is the corner of tile (0, 0), and the map grows in every direction).
    `server.wire.protocol.Rect` is the same shape, but the planner and explorer nodes that use this
    module must not load the web stack (pydantic) it comes with.

    Attributes:
        x0: First column.
        y0: First row (rows count up in y).
        w: Columns.
        h: Rows.
    """

    x0: int
    y0: int
    w: int
    h: int


@dataclass(frozen=True)
class MosaicUpdate:
    """What one message changed.

    Attributes:
        reframed: The frame (origin, cell size, tile size) is new, or the map was dropped for
            a new one: cells held before are gone; everything is to be sent again.
        grown: The dense array was reallocated (`TileMosaic.col0` / `row0` moved): arrays kept
            in step with it must be rebuilt.
        rects: Tiles (frame cells) whose cells changed.
    """

    reframed: bool = False
    grown: bool = False
    rects: tuple[CellRect, ...] = ()

    @property
    def changed(self) -> bool:
        """Anything at all changed."""
        return self.reframed or self.grown or bool(self.rects)

    def then(self, later: MosaicUpdate) -> MosaicUpdate:
        """What this update and a later one changed together."""
        return MosaicUpdate(
            self.reframed or later.reframed, self.grown or later.grown, self.rects + later.rects
        )


@dataclass
class TileMosaic:
    """The map as received, tile by tile (see the module docstring).

    Attributes:
        chunk_cells: The dense array grows in steps of this many cells, with this many unknown
            cells kept beyond the tiles held.
        max_cells: A message that would grow the dense array beyond this many cells is
            refused (ValueError).
        origin_x_m: World x of the frame's cell (0, 0) corner, m.
        origin_y_m: World y of it, m.
        cell_size_m: Side of a cell, m (0 before the first message).
        tile_cells: Side of a tile, cells.
        frame_generation: Raised whenever the cells held before are gone (`reframed`).
        map_generation: SLAM's generation of the newest tiles held (None: no tiles yet).
        col0: Frame column of the dense array's column 0.
        row0: Frame row of the dense array's row 0.
        t: Time of the newest message applied, s.
    """

    chunk_cells: int = 256
    max_cells: int = MAX_CELLS
    origin_x_m: float = 0.0
    origin_y_m: float = 0.0
    cell_size_m: float = 0.0
    tile_cells: int = DEFAULT_TILE_CELLS
    frame_generation: int = 0
    map_generation: int | None = None
    col0: int = 0
    row0: int = 0
    t: float = 0.0
    _cells: Cells = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int8))
    _tiles: dict[TileKey, int] = field(default_factory=dict)
    """Held tile -> the generation it came with."""
    _bounds_cache: tuple[tuple[float, float, float, float] | None] | None = None
    """`known_bounds_m`, until the next change (None: not computed)."""
    _doubted: tuple[tuple[float, float, float, int], int, int] | None = None
    """The frame and generation of the last message refused as not starting a new map, and
    how many such messages came in a row in that frame, generations not going down
    (`RESTART_BELIEVED`); None: the last message was taken."""

    # -- reads -------------------------------------------------------------------------------

    @property
    def empty(self) -> bool:
        """No tile held."""
        return not self._tiles

    @property
    def tile_count(self) -> int:
        """Tiles held."""
        return len(self._tiles)

    @property
    def cells(self) -> Cells:
        """The dense array (rows up in y), read-only; it changes in place with later messages."""
        view = self._cells.view()
        view.setflags(write=False)
        return view

    def grid(self) -> OccupancyGrid:
        """The dense array as a grid: the tiles held and the unknown margin around them."""
        c = self.cell_size_m
        x0 = self.origin_x_m + self.col0 * c
        y0 = self.origin_y_m + self.row0 * c
        return OccupancyGrid(self.cells, x0, y0, c, self.t)

    def known_rect(self) -> CellRect | None:
        """Bounding rectangle of the tiles held (frame cells), or None."""
        if not self._tiles:
            return None
        keys = np.array(list(self._tiles), dtype=np.int64)
        t = self.tile_cells
        tx0, ty0 = int(keys[:, 0].min()), int(keys[:, 1].min())
        tx1, ty1 = int(keys[:, 0].max()) + 1, int(keys[:, 1].max()) + 1
        return CellRect(tx0 * t, ty0 * t, (tx1 - tx0) * t, (ty1 - ty0) * t)

    def known_bounds_m(self) -> tuple[float, float, float, float] | None:
        """(x0, y0, x1, y1) of the known (not unknown) cells, world m, or None if there are
        none (computed once per change)."""
        if self._bounds_cache is None:
            self._bounds_cache = (self._known_cells_bounds(),)
        return self._bounds_cache[0]

    def _known_cells_bounds(self) -> tuple[float, float, float, float] | None:
        return None if self.cell_size_m <= 0 else known_bounds_m(self.grid())

    def rect_bounds_m(self, rect: CellRect) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) of a rectangle of frame cells, world m."""
        c = self.cell_size_m
        x0 = self.origin_x_m + rect.x0 * c
        y0 = self.origin_y_m + rect.y0 * c
        return x0, y0, x0 + rect.w * c, y0 + rect.h * c

    def known_grid(self) -> OccupancyGrid | None:
        """The tiles held, cropped to their bounding rectangle (for exports), or None."""
        rect = self.known_rect()
        if rect is None:
            return None
        return self.crop(rect)

    def crop(self, rect: CellRect) -> OccupancyGrid:
        """A copy of the cells of `rect` (unknown where the array does not reach)."""
        out = np.zeros((rect.h, rect.w), dtype=np.int8)
        h, w = self._cells.shape
        c0, r0 = max(rect.x0, self.col0), max(rect.y0, self.row0)
        c1 = min(rect.x0 + rect.w, self.col0 + w)
        r1 = min(rect.y0 + rect.h, self.row0 + h)
        if c1 > c0 and r1 > r0:
            out[r0 - rect.y0 : r1 - rect.y0, c0 - rect.x0 : c1 - rect.x0] = self._cells[
                r0 - self.row0 : r1 - self.row0, c0 - self.col0 : c1 - self.col0
            ]
        x0, y0, _, _ = self.rect_bounds_m(rect)
        return OccupancyGrid(out, x0, y0, self.cell_size_m, self.t)

    # -- tiles -------------------------------------------------------------------------------

    def apply_tiles(self, tiles: MapTiles) -> MosaicUpdate:
        """Take a SLAM_MAP_TILES message (see the module docstring for generations).

        A message the map cannot take is refused (ValueError) before anything changes, so the
        map held stays: tiles in another frame, or of a lower generation, that do not start a
        new map (`cleared`; a restarted SLAM's first message does) while tiles are held, unless
        `RESTART_BELIEVED` such messages came in a row (a restarted SLAM whose first message
        was lost); tiles that would grow the map beyond `max_cells`.
        """
        self.check_tiles(tiles)
        self._doubted = None
        reframed = self._reframe_if_needed(
            tiles.origin_x_m, tiles.origin_y_m, tiles.cell_size_m, tiles.tile_cells
        )
        held = self.map_generation
        rects: list[CellRect] = []
        if held is not None and (
            tiles.generation < held  # a restarted SLAM node counts from 1 again
            or (tiles.generation > held and tiles.cleared)
        ):
            rects += self._drop_all()
        grown = self._fit(tiles.tile_x, tiles.tile_y)
        self.map_generation = tiles.generation
        side = self.tile_cells
        for i in range(len(tiles)):
            key = (int(tiles.tile_x[i]), int(tiles.tile_y[i]))
            if self._write(key, tiles.cells[i]):
                rects.append(CellRect(key[0] * side, key[1] * side, side, side))
            self._tiles[key] = tiles.generation
        rects += self._drop_stale(tiles.generation, tiles.tile_count)
        self.t = max(self.t, tiles.t)
        if reframed or rects:
            self._bounds_cache = None
        return MosaicUpdate(reframed, grown, tuple(rects))

    def check_tiles(self, tiles: MapTiles) -> None:
        """ValueError for a message `apply_tiles` refuses (nothing changes; see there)."""
        if not (
            math.isfinite(tiles.origin_x_m)
            and math.isfinite(tiles.origin_y_m)
            and math.isfinite(tiles.cell_size_m)
            and tiles.cell_size_m > 0
            and tiles.tile_cells >= 1
        ):
            raise ValueError("map tiles need a finite frame, a cell size > 0 and tiles of a cell")
        held = self.map_generation
        same_frame = self._same_frame(
            tiles.origin_x_m, tiles.origin_y_m, tiles.cell_size_m, tiles.tile_cells
        )
        keep = same_frame and not (
            held is not None
            and (tiles.generation < held or (tiles.generation > held and tiles.cleared))
        )
        if tiles.tile_count < len(tiles):
            raise ValueError(f"map tiles: {len(tiles)} tiles of a map of {tiles.tile_count}")
        lower = held is not None and tiles.generation < held
        if self._tiles and not tiles.cleared and (not same_frame or lower):
            frame = (tiles.origin_x_m, tiles.origin_y_m, tiles.cell_size_m, tiles.tile_cells)
            last = self._doubted
            in_step = last is not None and last[0] == frame and last[1] <= tiles.generation
            count = last[2] + 1 if in_step and last is not None else 1
            self._doubted = (frame, tiles.generation, count)
            if count < RESTART_BELIEVED:
                what = (
                    "another frame"
                    if not same_frame
                    else f"generation {tiles.generation} of {tiles.tile_count} tiles"
                )
                raise ValueError(
                    f"map tiles in {what} (holding generation {held}) that do not start a new "
                    "map (cleared): dropped"
                )
        if len(tiles) == 0:
            return
        side = tiles.tile_cells
        xs, ys = tiles.tile_x.astype(np.int64), tiles.tile_y.astype(np.int64)
        c0, c1 = int(xs.min()) * side, (int(xs.max()) + 1) * side
        r0, r1 = int(ys.min()) * side, (int(ys.max()) + 1) * side
        x0, x1, y0, y1 = c0, c1, r0, r1
        if keep and self._cells.size:
            h, w = self._cells.shape
            c0, c1 = min(c0, self.col0), max(c1, self.col0 + w)
            r0, r1 = min(r0, self.row0), max(r1, self.row0 + h)
        margin = 3 * self.chunk_cells  # the chunk rounding and margin `_fit` adds
        self._check_size(r1 - r0 + margin, c1 - c0 + margin)
        reach_m = max(abs(x0), abs(x1), abs(y0), abs(y1)) * tiles.cell_size_m
        if reach_m > MAX_FRAME_M:
            raise ValueError(
                f"map tiles {reach_m:.3g} m from the frame origin (at most {MAX_FRAME_M:g} m)"
            )

    def _same_frame(self, ox: float, oy: float, cell: float, side: int) -> bool:
        c = self.cell_size_m
        return (
            c > 0
            and side == self.tile_cells
            and abs(cell - c) <= FRAME_TOLERANCE * c
            and abs(ox - self.origin_x_m) <= FRAME_TOLERANCE * c
            and abs(oy - self.origin_y_m) <= FRAME_TOLERANCE * c
        )

    def _drop_stale(self, generation: int, tile_count: int) -> list[CellRect]:
        """Drop tiles of older generations once the current one is complete."""
        current = sum(1 for g in self._tiles.values() if g == generation)
        if current < tile_count:
            return []
        stale = [key for key, g in self._tiles.items() if g != generation]
        return [self._drop(key) for key in stale]

    def _drop_all(self) -> list[CellRect]:
        return [self._drop(key) for key in list(self._tiles)]

    def _drop(self, key: TileKey) -> CellRect:
        side = self.tile_cells
        del self._tiles[key]
        r, c = key[1] * side - self.row0, key[0] * side - self.col0
        self._cells[r : r + side, c : c + side] = 0
        return CellRect(key[0] * side, key[1] * side, side, side)

    def _write(self, key: TileKey, cells: Cells) -> bool:
        """Write one tile's cells; True if any changed."""
        side = self.tile_cells
        r, c = key[1] * side - self.row0, key[0] * side - self.col0
        block = self._cells[r : r + side, c : c + side]
        if np.array_equal(block, cells):
            return False
        block[:, :] = cells
        return True

    # -- whole grids -------------------------------------------------------------------------

    def apply_grid(self, grid: OccupancyGrid, *, fill_only: bool = False) -> MosaicUpdate:
        """Take a whole SLAM_MAP.

        Args:
            grid: The map.
            fill_only: Only fill tiles not held (the tile stream is live and newer; the grid
                fills in what a late listener has not got yet). Else the grid is the map: a
                grid in another frame replaces everything, one in the same frame updates the
                tiles it covers.
        """
        if grid.width == 0 or grid.height == 0:
            return MosaicUpdate()
        offset = self._grid_offset(grid)
        reframed = False
        if offset is None:
            if fill_only and not self.empty:
                return MosaicUpdate()
            side = self.tile_cells if self.cell_size_m > 0 else DEFAULT_TILE_CELLS
            self._set_frame(grid.origin_x_m, grid.origin_y_m, grid.cell_size_m, side)
            reframed, offset = True, (0, 0)
        col, row = offset
        side = self.tile_cells
        tx0, ty0 = col // side, row // side
        tx1, ty1 = -(-(col + grid.width) // side), -(-(row + grid.height) // side)
        keys = [(tx, ty) for ty in range(ty0, ty1) for tx in range(tx0, tx1)]
        if fill_only:
            keys = [k for k in keys if k not in self._tiles]
        blocks = [self._grid_block(grid, col, row, k) for k in keys]
        chosen = [(k, b) for k, b in zip(keys, blocks, strict=True) if b.any() or k in self._tiles]
        if not chosen:
            return MosaicUpdate(reframed)
        grown = self._fit(np.array([k[0] for k, _ in chosen]), np.array([k[1] for k, _ in chosen]))
        generation = -1 if self.map_generation is None else self.map_generation
        rects = []
        for key, block in chosen:
            if self._write(key, block):
                rects.append(CellRect(key[0] * side, key[1] * side, side, side))
            if block.any():
                self._tiles[key] = self._tiles.get(key, generation)
            else:
                self._tiles.pop(key, None)
        self.t = max(self.t, grid.t)
        if reframed or rects:
            self._bounds_cache = None
        return MosaicUpdate(reframed, grown, tuple(rects))

    def _grid_block(self, grid: OccupancyGrid, col: int, row: int, key: TileKey) -> Cells:
        """The tile `key` of a grid whose cell (0, 0) is frame cell (col, row); where the grid
        does not cover the tile, the cells held stay."""
        side = self.tile_cells
        c0, r0 = key[0] * side, key[1] * side
        block = self._held_block(key)
        gc0, gr0 = max(c0, col), max(r0, row)
        gc1, gr1 = min(c0 + side, col + grid.width), min(r0 + side, row + grid.height)
        block[gr0 - r0 : gr1 - r0, gc0 - c0 : gc1 - c0] = grid.cells[
            gr0 - row : gr1 - row, gc0 - col : gc1 - col
        ]
        return block

    def _held_block(self, key: TileKey) -> Cells:
        side = self.tile_cells
        out = np.zeros((side, side), dtype=np.int8)
        if key not in self._tiles:
            return out
        r, c = key[1] * side - self.row0, key[0] * side - self.col0
        out[:, :] = self._cells[r : r + side, c : c + side]
        return out

    def _grid_offset(self, grid: OccupancyGrid) -> tuple[int, int] | None:
        """Frame cell of the grid's cell (0, 0) if it lies on this frame's cells, else None."""
        c = self.cell_size_m
        if c <= 0 or abs(grid.cell_size_m - c) > FRAME_TOLERANCE * c:
            return None
        fx = (grid.origin_x_m - self.origin_x_m) / c
        fy = (grid.origin_y_m - self.origin_y_m) / c
        col, row = round(fx), round(fy)
        if abs(fx - col) > 1e-2 or abs(fy - row) > 1e-2:
            return None
        return col, row

    # -- frame and dense array -----------------------------------------------------------------

    def _reframe_if_needed(self, ox: float, oy: float, cell: float, side: int) -> bool:
        if self._same_frame(ox, oy, cell, side):
            return False
        self._set_frame(ox, oy, cell, side)
        return True

    def _set_frame(self, ox: float, oy: float, cell: float, side: int) -> None:
        if not (math.isfinite(ox) and math.isfinite(oy) and math.isfinite(cell) and cell > 0):
            raise ValueError("map frame: origin and cell size must be finite, cell size > 0")
        self.origin_x_m, self.origin_y_m, self.cell_size_m = float(ox), float(oy), float(cell)
        self.tile_cells = int(side)
        self.frame_generation += 1
        self.map_generation = None
        self._tiles.clear()
        self._bounds_cache = None
        self._cells = np.zeros((0, 0), dtype=np.int8)
        self.col0 = self.row0 = 0

    def _check_size(self, rows: int, cols: int) -> None:
        if rows * cols > self.max_cells:
            raise ValueError(
                f"map tiles would make a {cols} x {rows}-cell map, more than {self.max_cells} "
                "cells (max_cells)"
            )

    def _fit(self, tile_x: npt.NDArray[np.integer], tile_y: npt.NDArray[np.integer]) -> bool:
        """Grow the dense array to hold these tiles (and every tile held) with at least
        `chunk_cells` unknown cells beyond them; True if it moved."""
        if len(tile_x) == 0:
            return False
        side, k = self.tile_cells, self.chunk_cells
        c0, r0 = int(tile_x.min()) * side, int(tile_y.min()) * side
        c1, r1 = (int(tile_x.max()) + 1) * side, (int(tile_y.max()) + 1) * side
        h, w = self._cells.shape
        inside = c0 - k >= self.col0 and r0 - k >= self.row0
        if h and inside and c1 + k <= self.col0 + w and r1 + k <= self.row0 + h:
            return False
        # the margin is counted from the tiles, and the old array stays inside the new one
        nc0, nr0 = (c0 // k - 1) * k, (r0 // k - 1) * k
        nc1, nr1 = (-(-c1 // k) + 1) * k, (-(-r1 // k) + 1) * k
        if h:
            nc0, nr0 = min(nc0, self.col0), min(nr0, self.row0)
            nc1, nr1 = max(nc1, self.col0 + w), max(nr1, self.row0 + h)
        self._check_size(nr1 - nr0, nc1 - nc0)
        grown = np.zeros((nr1 - nr0, nc1 - nc0), dtype=np.int8)
        if h:
            grown[self.row0 - nr0 : self.row0 - nr0 + h, self.col0 - nc0 : self.col0 - nc0 + w] = (
                self._cells
            )
        self._cells, self.col0, self.row0 = grown, nc0, nr0
        return True


@dataclass
class MapFeed:
    """SLAM_MAP_TILES and SLAM_MAP into one `TileMosaic`: while tiles come (within
    `tiles_timeout_s`), a whole map only fills in tiles not received yet; a map that comes
    alone (an MBot's SLAM) is the map. Time is passed in (wall time, s).

    Attributes:
        mosaic: The map as received.
        tiles_timeout_s: See `TILES_TIMEOUT_S`.
    """

    mosaic: TileMosaic = field(default_factory=TileMosaic)
    tiles_timeout_s: float = TILES_TIMEOUT_S
    _tiles_s: float = -math.inf
    _last_grid: OccupancyGrid | None = None

    def tiles_live(self, now_s: float) -> bool:
        """SLAM_MAP_TILES arrived within `tiles_timeout_s`."""
        return now_s - self._tiles_s <= self.tiles_timeout_s

    def on_tiles(self, tiles: MapTiles, now_s: float) -> MosaicUpdate:
        """A SLAM_MAP_TILES message; the first after whole maps alone is completed by the last
        of them (tiles it does not hold), so that a listener that joined late (or a replay
        seek) shows the whole map at once, not only the tiles of one message."""
        self._tiles_s = now_s
        update = self.mosaic.apply_tiles(tiles)
        if self._last_grid is not None:
            update = update.then(self.mosaic.apply_grid(self._last_grid, fill_only=True))
            self._last_grid = None
        return update

    def on_grid(self, grid: OccupancyGrid, now_s: float) -> MosaicUpdate:
        """A SLAM_MAP message: fills in while tiles come, else it is the map."""
        if self.tiles_live(now_s):
            return self.mosaic.apply_grid(grid, fill_only=True)
        self._last_grid = grid
        return self.mosaic.apply_grid(grid)

    def remember(self, grid: OccupancyGrid) -> None:
        """A SLAM_MAP shown as it came (tiles not live): kept to complete the first tiles."""
        self._last_grid = grid
