"""Planners picked by name, and planning on a SLAM map with optional dynamic thresholding."""

from __future__ import annotations

from typing import Protocol

from botlab.types import OccupancyGrid
from server.planning import astar
from server.planning.astar import GoalOccupied, NoPathFound, PlanResult, StartOccupied
from server.planning.config import PlannerConfig
from server.planning.cspace import CSpace, compute_cspace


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
