"""Frontier detection on a SLAM map: where to drive next to see more of the world.

A frontier cell is a known-free cell next to an unknown one (B. Yamauchi, "A Frontier-Based
Approach for Autonomous Exploration", CIRA 1997). Frontier cells are grouped into connected
clusters (`scipy.ndimage.label`, 8-connected), small clusters are dropped, and each cluster gets
a goal: a cell the robot can reach in the planner's C-space through known-free cells, on or
next to the cluster. Clusters are ranked by travel distance (a breadth-first search over the
reachable cells) minus a bonus for their size.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt
from scipy import ndimage

from botlab.types import OccupancyGrid, Pose2D
from server.planning.config import PlannerConfig
from server.planning.cspace import CSpace, compute_cspace
from server.planning.frames import (
    cells_to_world,
    grid_to_world,
    in_bounds,
    world_to_cells,
    world_to_grid,
)

BoolArray = npt.NDArray[np.bool_]
F64Array = npt.NDArray[np.float64]

_EIGHT = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True, kw_only=True)
class FrontierConfig:
    """Settings of frontier detection.

    Attributes:
        min_cells: Clusters with fewer frontier cells are ignored (noise, corners). Only cells
            where the robot can stand (outside the C-space margin) count: unknown specks along
            walls (holes in a wall's trace, its far side) are not places to explore.
        min_unknown_cells: Unknown regions (8-connected) smaller than this are holes between
            LIDAR rays in seen space, not unexplored space: they make no frontier.
        size_weight: Each metre of frontier length is worth this many metres less travel.
        size_cap_m: ... up to this length, m. Uncapped, a frontier at the LIDAR's range in a
            hall (75 m of cells on a building floor's 2.5 cm map) outweighed 20 m of travel, and
            the goal jumped between the largest clusters as they grew and shrank.
        goal_search_radius_m: When no cell of a cluster is reachable (it lies in the wall
            margin), the nearest reachable cell within this distance of it is the goal, m.
        start_search_radius_m: A robot cell inside the C-space margin starts the search from
            the nearest reachable cell within this distance, m.
        exclude_radius_m: Goals within this distance of an excluded point (a goal that failed)
            are skipped, m.
        min_goal_distance_m: Frontiers whose goal is closer than this to the robot are skipped
            (the robot already stands there and still sees unknown: they cannot be cleared by
            driving to them), m.
    """

    min_cells: int = 6
    min_unknown_cells: int = 40
    size_weight: float = 0.3
    size_cap_m: float = math.inf
    goal_search_radius_m: float = 0.3
    start_search_radius_m: float = 0.3
    exclude_radius_m: float = 0.25
    min_goal_distance_m: float = 0.1


@dataclass(frozen=True)
class Frontier:
    """One cluster of frontier cells and where to go to see it.

    Attributes:
        size_cells: Number of frontier cells.
        centroid_xy_m: Mean of the cluster's cell centres, m.
        goal_xy_m: A reachable point on or next to the cluster, m.
        distance_m: Travel distance from the robot to the goal (8-connected steps), m.
        cost: Ranking cost (lower first), m.
        near_m: Distance from the cluster's nearest cell to `find_frontiers`'s `near_xy_m`, m
            (inf without one): whether this is still the frontier of a goal chosen before.
    """

    size_cells: int
    centroid_xy_m: tuple[float, float]
    goal_xy_m: tuple[float, float]
    distance_m: float
    cost: float
    near_m: float = math.inf


def frontier_mask(
    grid: OccupancyGrid, planner: PlannerConfig, *, min_unknown_cells: int = 1
) -> BoolArray:
    """(H, W) bool: known-free cells with an unknown 8-neighbour (same thresholds as the planner).

    Unknown regions of fewer than `min_unknown_cells` cells are ignored. Cells beyond the
    grid's edge do not count as unknown.
    """
    cells = np.asarray(grid.cells, dtype=np.int8)
    free = cells < planner.free_threshold
    unknown = (cells >= planner.free_threshold) & (cells <= planner.occupied_threshold)
    if min_unknown_cells > 1:
        labels, _ = ndimage.label(unknown, structure=_EIGHT)
        sizes = np.bincount(labels.ravel())
        big = sizes >= min_unknown_cells
        big[0] = False
        unknown = big[labels]
    near_unknown = ndimage.binary_dilation(unknown, structure=_EIGHT)
    return np.asarray(free & near_unknown)


@numba.njit(cache=True)
def _bfs_steps(passable: BoolArray, start_r: int, start_c: int) -> npt.NDArray[np.int32]:
    """8-connected breadth-first step counts from a cell (-1 where unreachable).

    Diagonal steps need both side cells passable (no corner cutting), as in the planner.
    """
    h, w = passable.shape
    dist = np.full((h, w), -1, dtype=np.int32)
    queue = np.empty(h * w, dtype=np.int64)
    dist[start_r, start_c] = 0
    queue[0] = start_r * w + start_c
    head, tail = 0, 1
    while head < tail:
        k = queue[head]
        head += 1
        r, c = k // w, k % w
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                if dr == 0 and dc == 0:
                    continue
                nr, nc = r + dr, c + dc
                if nr < 0 or nr >= h or nc < 0 or nc >= w:
                    continue
                if not passable[nr, nc] or dist[nr, nc] >= 0:
                    continue
                if dr != 0 and dc != 0 and not (passable[r, nc] and passable[nr, c]):
                    continue
                dist[nr, nc] = dist[r, c] + 1
                queue[tail] = nr * w + nc
                tail += 1
    return dist


def reachable_steps(
    space: CSpace, known_free: BoolArray, start_xy_m: tuple[float, float], radius_m: float
) -> npt.NDArray[np.int32] | None:
    """Step counts over known-free, unblocked cells from the robot (-1 unreachable).

    Returns None if the robot is off the map or no passable cell lies within `radius_m`.
    """
    passable = known_free & ~space.blocked
    r, c = world_to_grid(space, *start_xy_m)
    if not in_bounds(space, r, c):
        return None
    if not passable[r, c]:
        k = max(math.ceil(radius_m / space.cell_size_m), 0)
        lo_r, lo_c = max(r - k, 0), max(c - k, 0)
        window = passable[lo_r : r + k + 1, lo_c : c + k + 1]
        rr, cc = np.nonzero(window)
        if rr.size == 0:
            return None
        d2 = (rr + lo_r - r) ** 2 + (cc + lo_c - c) ** 2
        i = int(np.argmin(d2))
        if d2[i] > (radius_m / space.cell_size_m) ** 2 + 1e-9:
            return None
        r, c = int(rr[i] + lo_r), int(cc[i] + lo_c)
    result: npt.NDArray[np.int32] = _bfs_steps(np.ascontiguousarray(passable), r, c)
    return result


def find_frontiers(
    grid: OccupancyGrid,
    robot_xy_m: tuple[float, float],
    planner: PlannerConfig,
    cfg: FrontierConfig,
    *,
    space: CSpace | None = None,
    exclude_xy_m: Sequence[tuple[float, float]] = (),
    near_xy_m: tuple[float, float] | None = None,
) -> list[Frontier]:
    """Reachable frontiers, best first.

    Args:
        grid: The SLAM map.
        robot_xy_m: Robot position (x, y), m, map frame.
        planner: Planner settings (thresholds and inflation must match the planner's).
        cfg: Frontier settings.
        space: The C-space of `grid` if already computed.
        exclude_xy_m: Points (failed goals) whose neighbourhood is skipped, m.
        near_xy_m: A point (the goal being driven to) whose distance to each cluster is given
            in `Frontier.near_m`, m.

    Returns:
        The frontiers with a reachable goal, sorted by cost; empty when the map is complete
        (as far as the robot can reach).
    """
    space = compute_cspace(grid, planner) if space is None else space
    cells = np.asarray(grid.cells, dtype=np.int8)
    known_free = cells < planner.free_threshold
    steps = reachable_steps(space, known_free, robot_xy_m, cfg.start_search_radius_m)
    if steps is None:
        return []
    mask = frontier_mask(grid, planner, min_unknown_cells=cfg.min_unknown_cells)
    labels, count = ndimage.label(mask & ~space.blocked, structure=_EIGHT)
    if count == 0:
        return []
    reachable = steps >= 0
    radius_cells = cfg.goal_search_radius_m / space.cell_size_m
    out: list[Frontier] = []
    for index, sl in enumerate(ndimage.find_objects(labels), start=1):
        if sl is None:
            continue
        rr, cc = np.nonzero(labels[sl] == index)
        if rr.size < cfg.min_cells:
            continue
        rr, cc = rr + sl[0].start, cc + sl[1].start
        goal = _cluster_goal(rr, cc, reachable, radius_cells)
        if goal is None:
            continue
        frontier = _make_frontier(space, rr, cc, goal, steps, cfg, near_xy_m)
        if _excluded(frontier.goal_xy_m, exclude_xy_m, cfg.exclude_radius_m):
            continue
        gx, gy = frontier.goal_xy_m
        if math.hypot(gx - robot_xy_m[0], gy - robot_xy_m[1]) < cfg.min_goal_distance_m:
            continue
        out.append(frontier)
    return sorted(out, key=lambda f: f.cost)


def _cluster_goal(
    rr: npt.NDArray[np.intp],
    cc: npt.NDArray[np.intp],
    reachable: BoolArray,
    radius_cells: float,
) -> tuple[int, int] | None:
    """The goal cell of a cluster: its reachable cell nearest its centroid, else the reachable
    cell nearest to the cluster (within the radius).

    The nearest reachable cells come from a distance transform of the cluster's bounding box
    grown by the radius only (one of the whole map took half of a search on a 2400 × 2400 map).
    """
    mr, mc = float(rr.mean()), float(cc.mean())
    ok = reachable[rr, cc]
    if ok.any():
        d2 = (rr - mr) ** 2 + (cc - mc) ** 2
        i = int(np.argmin(np.where(ok, d2, np.inf)))
        return int(rr[i]), int(cc[i])
    k = math.ceil(radius_cells) + 1
    r0, c0 = max(int(rr.min()) - k, 0), max(int(cc.min()) - k, 0)
    box = reachable[r0 : int(rr.max()) + k + 1, c0 : int(cc.max()) + k + 1]
    if not box.any():
        return None
    _, (near_r, near_c) = ndimage.distance_transform_edt(~box, return_indices=True)
    gr, gc = near_r[rr - r0, cc - c0] + r0, near_c[rr - r0, cc - c0] + c0
    close = ((gr - rr) ** 2 + (gc - cc) ** 2 <= radius_cells**2 + 1e-9) & reachable[gr, gc]
    if not close.any():
        return None
    d2 = (rr - mr) ** 2 + (cc - mc) ** 2
    i = int(np.argmin(np.where(close, d2, np.inf)))
    return int(gr[i]), int(gc[i])


def _make_frontier(
    space: CSpace,
    rr: npt.NDArray[np.intp],
    cc: npt.NDArray[np.intp],
    goal: tuple[int, int],
    steps: npt.NDArray[np.int32],
    cfg: FrontierConfig,
    near_xy_m: tuple[float, float] | None,
) -> Frontier:
    xy = cells_to_world(space, np.stack([rr, cc], axis=1).astype(np.int64))
    centroid = (float(xy[:, 0].mean()), float(xy[:, 1].mean()))
    distance_m = float(steps[goal]) * space.cell_size_m
    size_m = min(rr.size * space.cell_size_m, cfg.size_cap_m)
    near_m = math.inf
    if near_xy_m is not None:
        near_m = float(np.min(np.hypot(xy[:, 0] - near_xy_m[0], xy[:, 1] - near_xy_m[1])))
    return Frontier(
        size_cells=int(rr.size),
        centroid_xy_m=centroid,
        goal_xy_m=grid_to_world(space, *goal),
        distance_m=distance_m,
        cost=distance_m - cfg.size_weight * size_m,
        near_m=near_m,
    )


def _excluded(
    xy: tuple[float, float], exclude: Sequence[tuple[float, float]], radius_m: float
) -> bool:
    return any(math.hypot(xy[0] - ex, xy[1] - ey) < radius_m for ex, ey in exclude)


def known_free_fraction(
    grid: OccupancyGrid,
    world_free: BoolArray,
    world_frame: OccupancyGrid,
    planner: PlannerConfig,
    *,
    map_from_world: Pose2D | None = None,
    observed: bool = False,
) -> float:
    """Share of the world's free cells that the map knows as free (exploration coverage).

    With `observed`, a cell counts if the map is not unknown there (free or wall): SLAM draws
    walls a little thicker than they are, so the strict figure misses a thin shell along every
    wall that the robot did see.

    Each world free cell's centre is looked up in `grid` (cells off the map count as unknown).

    Args:
        grid: The SLAM map.
        world_free: (H, W) bool, the true free cells.
        world_frame: Any grid placed like `world_free` (origin and cell size).
        planner: Thresholds (known free = log-odds below `free_threshold`).
        map_from_world: The world frame in the map frame (SLAM maps start at the robot's start
            pose); None if the two frames are the same.
    """
    rows, cols = np.nonzero(world_free)
    if rows.size == 0:
        return 1.0
    xy = cells_to_world(world_frame, np.stack([rows, cols], axis=1).astype(np.int64))
    if map_from_world is not None:
        c, s = math.cos(map_from_world.theta), math.sin(map_from_world.theta)
        x, y = xy[:, 0].copy(), xy[:, 1].copy()
        xy[:, 0] = map_from_world.x + c * x - s * y
        xy[:, 1] = map_from_world.y + s * x + c * y
    rc = world_to_cells(grid, xy)
    gr, gc = rc[:, 0], rc[:, 1]
    inside = (gr >= 0) & (gr < grid.height) & (gc >= 0) & (gc < grid.width)
    known = np.zeros(rows.size, dtype=bool)
    values = np.asarray(grid.cells)[gr[inside], gc[inside]]
    if observed:
        known[inside] = (values < planner.free_threshold) | (values > planner.occupied_threshold)
    else:
        known[inside] = values < planner.free_threshold
    return float(known.mean())
