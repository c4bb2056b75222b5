"""The C-space overlay the dashboard draws over the map: walls grown by the robot's radius.

`cspace_cells(grid, params)`: 1 within `radius_m` of a wall cell, 2 closer than `clearance_m`,
0 elsewhere (uint8, the grid's shape). `CSpaceOverlay.update(grid)` gives the same result but
recomputes only the window the map changed in (grown by the clearance): a SLAM map changes near
the robot, so an update costs a fraction of a full distance transform.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from botlab.types import OccupancyGrid
from server.station.state import changed_rect

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CSpaceParams:
    """C-space overlay parameters: wall threshold (log-odds), radii (m)."""

    occupied_logodds: int
    radius_m: float
    clearance_m: float

    @classmethod
    def from_settings(cls, s: Any) -> CSpaceParams:
        """The settings' values, or the planner's defaults where they are None."""
        try:
            from server.planning.config import PlannerConfig

            cfg = PlannerConfig()
            defaults = (cfg.occupied_threshold, cfg.inflation_radius_m, cfg.clearance_distance_m)
        except ImportError:  # the planner package is optional for the server
            defaults = (s.map_occupied_logodds, 0.1, 0.2)
        return cls(
            defaults[0] if s.cspace_occupied_logodds is None else s.cspace_occupied_logodds,
            defaults[1] if s.cspace_robot_radius_m is None else s.cspace_robot_radius_m,
            defaults[2] if s.cspace_clearance_m is None else s.cspace_clearance_m,
        )


def cells_near_walls(walls: npt.NDArray[np.bool_], max_sq_cells: int) -> npt.NDArray[np.bool_]:
    """Cells with a wall cell at most `sqrt(max_sq_cells)` cells away (centre to centre).

    Exact, in numpy alone: the disc is cut into rows; for each row offset, a window sum along
    the columns (prefix sums) tells which cells have a wall in that row of their disc. The
    planner's distance transform (numba) would load numba and LLVM into the server (about 90 MB
    of RSS), scipy's another 25 MB.

    Args:
        walls: (H, W) bool.
        max_sq_cells: Largest squared distance counted, cells^2 (negative: no cell).

    Returns:
        (H, W) bool.
    """
    h, w = walls.shape
    out = np.zeros((h, w), dtype=np.bool_)
    if max_sq_cells < 0 or h == 0 or w == 0:
        return out
    reach = math.isqrt(max_sq_cells)
    padded = np.zeros((h, w + 2 * reach + 1), dtype=np.int32)
    np.cumsum(walls, axis=1, dtype=np.int32, out=padded[:, reach + 1 : reach + 1 + w])
    padded[:, reach + 1 + w :] = padded[:, reach + w : reach + 1 + w]
    for dr in range(-reach, reach + 1):
        half = math.isqrt(max_sq_cells - dr * dr)
        lo = reach - half  # prefix sums before column c - half, padded
        hit = padded[:, lo + 2 * half + 1 : lo + 2 * half + 1 + w] > padded[:, lo : lo + w]
        if dr >= 0:
            out[: h - dr] |= hit[dr:]
        else:
            out[-dr:] |= hit[: h + dr]
    return out


def _largest_sq_cells(within: Callable[[int], bool], limit: int) -> int:
    """The largest squared distance d (cells^2, 0 <= d <= limit) with `within(d)`, or -1."""
    best = -1
    for d in range(limit + 1):
        if not within(d):
            break
        best = d
    return best


def cspace_cells(grid: OccupancyGrid, params: CSpaceParams) -> npt.NDArray[np.uint8]:
    """C-space overlay of a grid: 1 within `radius_m` of a wall, 2 closer than `clearance_m`."""
    walls = np.asarray(grid.cells > params.occupied_logodds)
    out = np.zeros(grid.cells.shape, dtype=np.uint8)
    if not walls.any():
        return out
    cell2 = grid.cell_size_m**2
    limit = math.ceil(max(params.radius_m, params.clearance_m) ** 2 / cell2) + 1
    # the same comparisons as on exact squared distances (integers), so the same cells
    clear_sq = _largest_sq_cells(lambda d: d * cell2 < params.clearance_m**2, limit)
    radius_sq = _largest_sq_cells(lambda d: d * cell2 <= params.radius_m**2 + 1e-12, limit)
    out[cells_near_walls(walls, clear_sq)] = 2
    out[cells_near_walls(walls, radius_sq)] = 1
    return out


class CSpaceOverlay:
    """Incremental `cspace_cells`: keeps the last grid and overlay (not thread-safe: one user)."""

    def __init__(self, params: CSpaceParams) -> None:
        self.params = params
        self._cells: npt.NDArray[np.int8] | None = None
        self._frame: tuple[float, float, float] | None = None
        self._overlay: npt.NDArray[np.uint8] | None = None

    def update(self, grid: OccupancyGrid) -> npt.NDArray[np.uint8]:
        """The overlay of `grid` (a new array; the previous one is not modified)."""
        frame = (grid.origin_x_m, grid.origin_y_m, grid.cell_size_m)
        cells = np.asarray(grid.cells, dtype=np.int8)
        old = self._cells
        if old is None or self._overlay is None or old.shape != cells.shape or self._frame != frame:
            overlay = cspace_cells(grid, self.params)
        else:
            rect = changed_rect(old, cells)
            if rect is None:
                return self._overlay
            overlay = self._overlay.copy()
            margin = (
                math.ceil(max(self.params.radius_m, self.params.clearance_m) / grid.cell_size_m) + 1
            )
            h, w = cells.shape
            # cells of the window can only be affected by walls within `margin` of it
            r0, r1 = max(0, rect.y0 - margin), min(h, rect.y0 + rect.h + margin)
            c0, c1 = max(0, rect.x0 - margin), min(w, rect.x0 + rect.w + margin)
            R0, R1 = max(0, r0 - margin), min(h, r1 + margin)
            C0, C1 = max(0, c0 - margin), min(w, c1 + margin)
            sub = OccupancyGrid(cells[R0:R1, C0:C1], 0.0, 0.0, grid.cell_size_m)
            part = cspace_cells(sub, self.params)
            overlay[r0:r1, c0:c1] = part[r0 - R0 : r1 - R0, c0 - C0 : c1 - C0]
        self._cells = cells.copy()
        self._frame = frame
        self._overlay = overlay
        return overlay


class CSpaceWorker:
    """Computes the C-space overlay off the LCM thread; only the newest map waits its turn.

    Args:
        params: The overlay's radii and wall threshold.
        done: Called with each grid and its overlay (on the worker's thread).
    """

    def __init__(
        self,
        params: CSpaceParams,
        done: Callable[[npt.NDArray[np.uint8], OccupancyGrid], object],
        on_error: Callable[[str], object] | None = None,
    ) -> None:
        self.overlay = CSpaceOverlay(params)
        self._done = done
        self._on_error = on_error
        self._pending: OccupancyGrid | None = None
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def submit(self, grid: OccupancyGrid) -> None:
        with self._lock:
            self._pending = grid
        self._wake.set()

    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="cspace", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    def _run(self) -> None:
        while not self._stop.is_set():
            self._wake.wait()
            self._wake.clear()
            with self._lock:
                grid, self._pending = self._pending, None
            if grid is not None and not self._stop.is_set():
                try:
                    self._done(self.overlay.update(grid), grid)
                except Exception as exc:  # one bad grid must not end the worker
                    log.exception("C-space overlay failed")
                    if self._on_error is not None:
                        self._on_error(f"C-space overlay failed: {exc!r}")
