"""The planner on a growing map: C-space upkeep per SLAM_MAP_TILES message, and goals beyond it.

The office world (44 x 34 m) at 2.5 cm is revealed in 32-cell tiles, nearest the start first,
in messages of 16 tiles (about what SLAM sends at 2 Hz while the robot drives). Per message:

- `MapSpace.apply_tiles` (the C-space recomputed around the changed tiles, the array grown in
  chunks), against the baseline measured in the same run: `compute_cspace` on the whole map,
  what a planner fed only whole SLAM_MAPs does on each one.
- Plans from the start to goals 10, 25 and 45 m beyond the known map (`plan_beyond_map`, the
  search bounded by `max_plan_cells`), with half of the office known.

Run: `.venv/bin/python bench/growing_map.py` (figures are medians; a quiet machine for real ones).
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable

import numpy as np

from bot.world import load_world
from botlab.messages import MapTiles
from botlab.types import OccupancyGrid, Pose2D
from server.planning.config import PlannerConfig
from server.planning.cspace import CSpace, coarsen_cspace, compute_cspace, pad_cspace
from server.planning.mapspace import MapSpace
from server.planning.session import PlannerSession

SIDE = 32
PER_MESSAGE = 16
CFG = PlannerConfig()


def office_logodds() -> tuple[OccupancyGrid, tuple[float, float]]:
    """The office as SLAM would map it: walls +127, free -127, at 2.5 cm; and the start, m."""
    world = load_world("office")
    grid = world.to_occupancy_grid()
    cells = grid.cells
    cells = np.repeat(np.repeat(cells, 2, axis=0), 2, axis=1)
    start = world.start
    return OccupancyGrid(cells, grid.origin_x_m, grid.origin_y_m, grid.cell_size_m / 2), (
        start.x,
        start.y,
    )


def tile_messages(grid: OccupancyGrid, start_xy: tuple[float, float]) -> list[MapTiles]:
    """The grid's tiles in order of distance from the start, PER_MESSAGE to a message."""
    rows, cols = -(-grid.height // SIDE), -(-grid.width // SIDE)
    padded = np.zeros((rows * SIDE, cols * SIDE), dtype=np.int8)
    padded[: grid.height, : grid.width] = grid.cells
    blocks = padded.reshape(rows, SIDE, cols, SIDE).swapaxes(1, 2)
    c = grid.cell_size_m
    keys = sorted(
        ((tx, ty) for ty in range(rows) for tx in range(cols)),
        key=lambda k: math.hypot(
            grid.origin_x_m + (k[0] + 0.5) * SIDE * c - start_xy[0],
            grid.origin_y_m + (k[1] + 0.5) * SIDE * c - start_xy[1],
        ),
    )
    messages = []
    for i in range(0, len(keys), PER_MESSAGE):
        chunk = keys[i : i + PER_MESSAGE]
        messages.append(
            MapTiles(
                generation=1,
                cleared=True,
                tile_count=len(keys),
                origin_x_m=grid.origin_x_m,
                origin_y_m=grid.origin_y_m,
                cell_size_m=c,
                tile_x=np.array([k[0] for k in chunk], dtype=np.int32),
                tile_y=np.array([k[1] for k in chunk], dtype=np.int32),
                cells=np.stack([blocks[ty, tx] for tx, ty in chunk]),
            )
        )
    return messages


def main() -> None:
    grid, start = office_logodds()
    messages = tile_messages(grid, start)
    maps = MapSpace(CFG)
    incremental, whole, every = [], [], max(1, len(messages) // 12)
    session = PlannerSession(cfg=CFG)
    for k, msg in enumerate(messages):
        t0 = time.perf_counter()
        maps.apply_tiles(msg, now_s=float(k))
        incremental.append((time.perf_counter() - t0) * 1e3)
        if k % every == 0:  # the baseline is slow: sampled along the growth
            assert maps.grid is not None
            t0 = time.perf_counter()
            compute_cspace(maps.grid, CFG)
            whole.append((time.perf_counter() - t0) * 1e3)
        if k == len(messages) // 2:
            session.maps, session.cfg = None, CFG
            for m in messages[: k + 1]:
                session.set_tiles(m, now_s=0.0)
    assert maps.grid is not None
    print(f"office at 2.5 cm: {len(messages)} messages of {PER_MESSAGE} tiles of {SIDE}^2 cells")
    print(f"final array {maps.grid.width} x {maps.grid.height} cells")
    print(f"C-space per message, incremental (MapSpace): {statistics.median(incremental):.1f} ms")
    print(f"C-space per message, whole map (baseline):   {statistics.median(whole):.1f} ms")

    session.on_slam_pose(Pose2D(start[0], start[1], 0.0), now_s=0.0)
    bounds = session.maps.mosaic.known_bounds_m() if session.maps else None
    assert bounds is not None
    print(f"half known: x {bounds[0]:.1f}..{bounds[2]:.1f} m, y {bounds[1]:.1f}..{bounds[3]:.1f} m")
    assert session.space is not None
    space = session.space
    ours = _median_ms(lambda: coarsen_cspace(space, 2, unknown_blocked=False, unknown_cost=0.3))
    ref = _median_ms(lambda: numpy_coarsen(space, 2, unknown_cost=0.3))
    a, b = (
        coarsen_cspace(space, 2, unknown_blocked=False, unknown_cost=0.3),
        numpy_coarsen(space, 2, unknown_cost=0.3),
    )
    assert all(
        np.array_equal(x, y)
        for x, y in (
            (a.blocked, b[0]),
            (a.penalty, b[1]),
            (a.clearance_m, b[2]),
            (a.unknown, b[3]),
        )
    )
    print(
        f"2 x 2 merge of the {space.width} x {space.height} C-space (searches beyond 4 M cells): "
        f"{ours:.1f} ms (numba); numpy reshape and reduce (before), same run: {ref:.1f} ms"
    )
    for beyond in (10.0, 25.0, 45.0):
        goal = Pose2D(bounds[2] + beyond, start[1], 0.0)
        times, message = [], ""
        for _ in range(3):
            t0 = time.perf_counter()
            out = session.on_request(goal, now_s=0.0)
            times.append((time.perf_counter() - t0) * 1e3)
            message = f"{out.status.result.name}: {out.status.message}"
        print(f"goal {beyond:.0f} m beyond: median {statistics.median(times):.0f} ms ({message})")


def _median_ms(fn: Callable[[], object], repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def numpy_coarsen(
    space: CSpace, factor: int, *, unknown_cost: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The merge as `coarsen_cspace` did it before (numpy: pad, reshape, reduce), unknown free."""
    h, w = space.blocked.shape
    ph, pw = -(-h // factor) * factor - h, -(-w // factor) * factor - w
    padded = pad_cspace(space, (0, 0), (ph, pw), unknown_blocked=False, unknown_cost=unknown_cost)
    rows, cols = (h + ph) // factor, (w + pw) // factor

    def merged(a: np.ndarray) -> np.ndarray:
        return a.reshape(rows, factor, cols, factor).swapaxes(1, 2).reshape(rows, cols, -1)

    return (
        np.asarray(merged(padded.blocked).any(axis=2)),
        merged(padded.penalty).max(axis=2),
        merged(padded.clearance_m).min(axis=2),
        np.asarray(merged(padded.unknown).all(axis=2)),
    )


if __name__ == "__main__":
    main()
