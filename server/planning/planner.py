"""Planners picked by name, planning on a SLAM map with optional dynamic thresholding, and
planning to a goal beyond the map through unknown space."""

from __future__ import annotations

import math
from typing import Protocol

from botlab.maptiles import distance_beyond_m
from botlab.types import OccupancyGrid
from server.planning import astar
from server.planning.astar import (
    GoalOccupied,
    GoalOutsideMap,
    NoPathFound,
    PlanResult,
    StartOccupied,
)
from server.planning.config import PlannerConfig
from server.planning.cspace import (
    CSpace,
    coarsen_cspace,
    compute_cspace,
    pad_cspace,
    unknown_penalty,
)
from server.planning.frames import world_in_bounds

Bounds = tuple[float, float, float, float]
"""(x0, y0, x1, y1), m."""


class Planner(Protocol):
    """A grid planner: C-space, start and goal (map frame, m) in, path out or a typed error."""

    name: str

    def plan(
        self,
        space: CSpace,
        start_xy_m: tuple[float, float],
        goal_xy_m: tuple[float, float],
        cfg: PlannerConfig,
    ) -> PlanResult: ...


class AStarPlanner:
    """8-connected A* (`server.planning.astar.plan`)."""

    name = "astar"

    def plan(
        self,
        space: CSpace,
        start_xy_m: tuple[float, float],
        goal_xy_m: tuple[float, float],
        cfg: PlannerConfig,
    ) -> PlanResult:
        return astar.plan(space, start_xy_m, goal_xy_m, cfg)


PLANNERS: dict[str, Planner] = {"astar": AStarPlanner()}


def get_planner(name: str) -> Planner:
    """The planner registered under `name` (e.g. "astar")."""
    try:
        return PLANNERS[name]
    except KeyError:
        raise ValueError(f"unknown planner {name!r}; known: {sorted(PLANNERS)}") from None


def plan_on_map(
    grid: OccupancyGrid,
    start_xy_m: tuple[float, float],
    goal_xy_m: tuple[float, float],
    cfg: PlannerConfig,
    *,
    space: CSpace | None = None,
    planner: str = "astar",
) -> tuple[PlanResult, CSpace]:
    """Plan on a SLAM map; with `cfg.dynamic_thresholding`, relax the wall threshold on failure.

    Args:
        grid: The SLAM map.
        start_xy_m: Start (x, y), m.
        goal_xy_m: Goal (x, y), m.
        cfg: Planner settings.
        space: The map's C-space at `cfg.occupied_threshold`, if already computed.
        planner: Planner name.

    Returns:
        The path and the C-space it was planned on (a relaxed one if thresholding kicked in).

    Raises:
        The planner's typed errors, from the strictest threshold if every threshold fails.
    """
    chosen = get_planner(planner)
    space = compute_cspace(grid, cfg) if space is None else space
    try:
        return chosen.plan(space, start_xy_m, goal_xy_m, cfg), space
    except (NoPathFound, GoalOccupied, StartOccupied) as first_error:
        if not cfg.dynamic_thresholding:
            raise
        for threshold in cfg.dynamic_thresholds:
            if threshold <= space.occupied_threshold:
                continue
            relaxed = compute_cspace(grid, cfg, occupied_threshold=threshold)
            try:
                return chosen.plan(relaxed, start_xy_m, goal_xy_m, cfg), relaxed
            except (NoPathFound, GoalOccupied, StartOccupied):
                continue
        raise first_error from None


def check_goal_beyond(bounds: Bounds | None, x_m: float, y_m: float, cfg: PlannerConfig) -> None:
    """GoalOutsideMap (with the reason) for a goal the planner will not plan to beyond the
    known map `bounds` (None: no map yet, anything goes)."""
    if bounds is None:
        return
    beyond = distance_beyond_m(bounds, x_m, y_m)
    if beyond <= 0.0:
        return
    x0, y0, x1, y1 = bounds
    where = (
        f"goal ({x_m:.2f}, {y_m:.2f}) m is {beyond:.1f} m beyond the known map "
        f"(x {x0:.2f}..{x1:.2f} m, y {y0:.2f}..{y1:.2f} m)"
    )
    if not cfg.unknown_as_free:
        raise GoalOutsideMap(f"{where}, and unknown space is blocked (--unknown-blocked)")
    if beyond > cfg.max_goal_beyond_m:
        raise GoalOutsideMap(
            f"{where}: goals are planned to through unknown space up to "
            f"{cfg.max_goal_beyond_m:.1f} m beyond it (max_goal_beyond_m)"
        )


def plan_beyond_map(
    space: CSpace,
    known: Bounds | None,
    start_xy_m: tuple[float, float],
    goal_xy_m: tuple[float, float],
    cfg: PlannerConfig,
    *,
    planner: str = "astar",
) -> tuple[PlanResult, int]:
    """Plan where the start or the goal lies off `space`: optimistically, through unknown space.

    The C-space is padded with unknown (free) cells to hold both, with `cfg.beyond_margin_m`
    around them; an area of more than `cfg.max_plan_cells` cells is searched with cells merged
    (a merged cell is blocked if any of its cells is), so the search stays bounded. Walls of
    `space` must not reach its edge (the map keeps a margin of unknown cells).

    Args:
        space: The C-space of the map.
        known: The known map's box (x0, y0, x1, y1), m: a goal farther than
            `cfg.max_goal_beyond_m` beyond it is refused; None: the whole of `space`.
        start_xy_m: Start (x, y), m.
        goal_xy_m: Goal (x, y), m.
        cfg: Planner settings.
        planner: Planner name.

    Returns:
        The path, and the number of cells merged per side (1: none).

    Raises:
        GoalOutsideMap (too far, or unknown space is blocked), and the planner's typed errors.
    """
    cell = space.cell_size_m
    array = (
        space.origin_x_m,
        space.origin_y_m,
        space.origin_x_m + space.width * cell,
        space.origin_y_m + space.height * cell,
    )
    check_goal_beyond(known or array, *goal_xy_m, cfg)
    if not cfg.unknown_as_free:
        raise GoalOutsideMap("the start is off the map, and unknown space is blocked")
    margin = cfg.beyond_margin_m + cfg.goal_search_radius_m
    xs = (min(start_xy_m[0], goal_xy_m[0]) - margin, max(start_xy_m[0], goal_xy_m[0]) + margin)
    ys = (min(start_xy_m[1], goal_xy_m[1]) - margin, max(start_xy_m[1], goal_xy_m[1]) + margin)
    width_m = max(xs[1], array[2]) - min(xs[0], array[0])
    height_m = max(ys[1], array[3]) - min(ys[0], array[1])
    factor = max(1, math.ceil(math.sqrt(width_m * height_m / cell**2 / cfg.max_plan_cells)))
    # merge first, then pad at the merged size: the padding never exists at full resolution
    cost = unknown_penalty(cfg)
    merged = coarsen_cspace(space, factor, unknown_blocked=False, unknown_cost=cost)
    step = merged.cell_size_m
    x0, y0 = merged.origin_x_m, merged.origin_y_m
    x1, y1 = x0 + merged.width * step, y0 + merged.height * step
    left, below = max(0, math.ceil((x0 - xs[0]) / step)), max(0, math.ceil((y0 - ys[0]) / step))
    right, above = max(0, math.ceil((xs[1] - x1) / step)), max(0, math.ceil((ys[1] - y1) / step))
    coarse = pad_cspace(
        merged, (below, left), (above, right), unknown_blocked=False, unknown_cost=cost
    )
    assert world_in_bounds(coarse, *goal_xy_m) and world_in_bounds(coarse, *start_xy_m)
    return get_planner(planner).plan(coarse, start_xy_m, goal_xy_m, cfg), factor
