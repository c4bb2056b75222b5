"""The growing SLAM map and its C-space, kept up to date tile by tile (planner and explorer).

`MapSpace` holds a `botlab.maptiles.TileMosaic` fed by SLAM_MAP_TILES (`apply_tiles`) and
SLAM_MAP (`apply_grid`: while tiles come, a whole map only fills in tiles not received yet; a
map that comes alone, as an MBot's does, is the map). Each update recomputes the C-space only
around the tiles that changed (`update_cspace`); when the map's array grows the old C-space is
moved into the new one (`grow_cspace`), never recomputed whole. Pure: time is passed in.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from botlab.maptiles import MapFeed, MosaicUpdate, TileMosaic
from botlab.messages import MapTiles
from botlab.types import OccupancyGrid
from server.planning.config import PlannerConfig
from server.planning.cspace import (
    CellWindow,
    CSpace,
    compute_cspace,
    grow_cspace,
    unknown_penalty,
    update_cspace,
)


@dataclass
class MapSpace:
    """The map (a `TileMosaic`) and its C-space.

    Attributes:
        cfg: Planner settings of the C-space.
        feed: The map as received (tiles and whole maps).
        space: Its C-space (None before any map).
        updates: Map messages that changed something.
    """

    cfg: PlannerConfig = field(default_factory=PlannerConfig)
    feed: MapFeed = field(default_factory=MapFeed)
    space: CSpace | None = None
    updates: int = 0
    _anchor: tuple[int, int] = (0, 0)

    @property
    def mosaic(self) -> TileMosaic:
        """The map as received."""
        return self.feed.mosaic

    @property
    def tiles_timeout_s(self) -> float:
        """See `TILES_TIMEOUT_S`."""
        return self.feed.tiles_timeout_s

    @property
    def grid(self) -> OccupancyGrid | None:
        """The map as one grid (the tiles held and an unknown margin), or None before any."""
        return None if self.space is None else self.mosaic.grid()

    def apply_tiles(self, tiles: MapTiles, now_s: float) -> bool:
        """A SLAM_MAP_TILES message; True if the map changed."""
        return self._follow(self.feed.on_tiles(tiles, now_s))

    def apply_grid(self, grid: OccupancyGrid, now_s: float) -> bool:
        """A SLAM_MAP message; True if the map changed."""
        return self._follow(self.feed.on_grid(grid, now_s))

    def _follow(self, update: MosaicUpdate) -> bool:
        m = self.mosaic
        if m.cell_size_m <= 0 or (self.space is not None and not update.changed):
            return False
        grid = m.grid()
        reach_cells = self.space.reach_m / m.cell_size_m if self.space is not None else 0.0
        if self.space is None or update.reframed or (update.grown and reach_cells >= m.chunk_cells):
            # (walls reach past the unknown margin the array keeps: growing needs them all)
            self.space = compute_cspace(grid, self.cfg)
        else:
            if update.grown:
                rows, cols = m.row0 - self._anchor[1], m.col0 - self._anchor[0]
                self.space = grow_cspace(
                    self.space,
                    grid.cells.shape,
                    -rows,
                    -cols,
                    unknown_blocked=not self.cfg.unknown_as_free,
                    unknown_cost=unknown_penalty(self.cfg),
                )
            windows: list[CellWindow] = [
                (r.y0 - m.row0, r.x0 - m.col0, r.y0 - m.row0 + r.h, r.x0 - m.col0 + r.w)
                for r in update.rects
            ]
            self.space = update_cspace(self.space, grid.cells, windows, self.cfg)
        self._anchor = (m.col0, m.row0)
        self.updates += 1
        return True
