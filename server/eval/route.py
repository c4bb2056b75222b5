"""A scripted drive through a known world: a route of waypoints and a follower.

The route is planned on the true map (this is the evaluation's driver, not the robot's own
planner): Dijkstra on the grid cells with enough clearance, preferring corridor centres, through
seeded random goals. The follower steers by the true pose toward a look-ahead point.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from bot.world import World
from botlab.types import Pose2D, wrap_angle


@dataclass(frozen=True)
class FollowerConfig:
    """Waypoint follower.

    Attributes:
        speed_m_s: Cruise speed, m/s.
        turn_rate_rad_s: Largest turn rate, rad/s.
        lookahead_m: Distance of the aim point along the route, m.
        turn_in_place_rad: Heading errors above this turn on the spot, rad.
        heading_gain: Turn rate per rad of heading error, 1/s.
    """

    speed_m_s: float = 0.2
    turn_rate_rad_s: float = 1.5
    lookahead_m: float = 0.15
    turn_in_place_rad: float = 0.7
    heading_gain: float = 3.0


def clearance_m(world: World) -> np.ndarray:
    """(H, W) distance from each free cell to the nearest solid cell, m."""
    dist: np.ndarray = ndimage.distance_transform_edt(~world.occupied) * world.resolution_m
    return dist


def _neighbours() -> list[tuple[int, int, float]]:
    return [(dr, dc, math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]


def shortest_path(
    clearance: np.ndarray, start: tuple[int, int], goal: tuple[int, int], min_clear_m: float
) -> list[tuple[int, int]]:
    """Dijkstra over cells with clearance ≥ min_clear_m (metres), cost growing near walls."""
    height, width = clearance.shape
    cost = {start: 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    heap = [(0.0, start)]
    steps = _neighbours()
    while heap:
        c, cell = heapq.heappop(heap)
        if cell == goal:
            break
        if c > cost.get(cell, math.inf):
            continue
        r, q = cell
        for dr, dc, length in steps:
            nr, nc = r + dr, q + dc
            if not (0 <= nr < height and 0 <= nc < width) or clearance[nr, nc] < min_clear_m:
                continue
            step = length * (1.0 + 0.1 / clearance[nr, nc])
            if c + step < cost.get((nr, nc), math.inf):
                cost[(nr, nc)] = c + step
                parent[(nr, nc)] = cell
                heapq.heappush(heap, (c + step, (nr, nc)))
    if goal not in cost:
        return []
    path = [goal]
    while path[-1] != start:
        path.append(parent[path[-1]])
    return path[::-1]


def plan_route(
    world: World,
    start: Pose2D,
    *,
    length_m: float,
    seed: int = 0,
    min_clearance_m: float = 0.12,
    goal_clearance_m: float = 0.17,
) -> list[tuple[float, float]]:
    """Waypoints (m) from `start` through random reachable goals, at least `length_m` long."""
    rng = np.random.default_rng(seed)
    clear = clearance_m(world)
    res = world.resolution_m
    candidates = np.argwhere(clear >= goal_clearance_m)
    row, col = world.cell_of(start.x, start.y)
    cell = (int(row), int(col))
    route: list[tuple[float, float]] = [(start.x, start.y)]
    total = 0.0
    attempts = 0
    while total < length_m and attempts < 200 and len(candidates):
        attempts += 1
        goal_rc = candidates[rng.integers(len(candidates))]
        goal = (int(goal_rc[0]), int(goal_rc[1]))
        path = shortest_path(clear, cell, goal, min_clearance_m)
        if len(path) < 20:
            continue
        for r, c in [*path[4::4], path[-1]]:
            x = world.origin_x_m + (c + 0.5) * res
            y = world.origin_y_m + (r + 0.5) * res
            total += math.hypot(x - route[-1][0], y - route[-1][1])
            route.append((x, y))
        cell = goal
    return route


class RouteFollower:
    """Pure pursuit along a waypoint list; `command(pose)` gives (vx m/s, wz rad/s)."""

    def __init__(self, route: list[tuple[float, float]], config: FollowerConfig | None = None):
        self.route = route
        self.config = config or FollowerConfig()
        self.index = 0

    @property
    def done(self) -> bool:
        return self.index >= len(self.route) - 1

    def command(self, pose: Pose2D) -> tuple[float, float]:
        c = self.config
        while not self.done:
            x, y = self.route[self.index + 1]
            if math.hypot(x - pose.x, y - pose.y) > c.lookahead_m:
                break
            self.index += 1
        if self.done:
            return 0.0, 0.0
        x, y = self.route[self.index + 1]
        error = wrap_angle(math.atan2(y - pose.y, x - pose.x) - pose.theta)
        wz = max(-c.turn_rate_rad_s, min(c.turn_rate_rad_s, c.heading_gain * error))
        if abs(error) > c.turn_in_place_rad:
            return 0.0, wz
        return c.speed_m_s * math.cos(error), wz


def steer_for(
    wall_s: float,
    follower: RouteFollower,
    truth: list[Pose2D],
    send: Callable[[float, float, float], None],
    spin: Callable[[], object],
    *,
    command_period_s: float = 0.02,
    clock: Callable[[], float] = time.monotonic,
) -> None:
    """Drive a live bot along `follower`'s route for `wall_s` of `clock` time.

    Between commands `spin()` steps whatever runs in this thread (a node under test); every
    `command_period_s` the follower's (vx, wz) for the latest true pose (`truth`, appended by
    a subscriber) goes out as `send(vx m/s, wz rad/s, t s of that pose)`.
    """
    deadline, last_command = clock() + wall_s, -math.inf
    while clock() < deadline:
        spin()
        if truth and clock() - last_command > command_period_s:
            vx, wz = follower.command(truth[-1])
            send(vx, wz, truth[-1].t)
            last_command = clock()
