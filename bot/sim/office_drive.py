"""The scripted drive of the office world: figure eights along the corridor centre lines.

The office (`bot/worlds/make_worlds.py`, `make_office`) has a 2 m corridor ring whose centre
line runs at x = 7 / 37 m and y = 7 / 27 m, and a central corridor at x = 22 m: two loops, a
west one and an east one. One figure eight from the start (7, 10) goes north, round the west
loop through the central corridor, round the east loop, and back: 140 m, closing each loop
once. `drive_office` follows it with the pure-pursuit follower on the true pose (a test
harness, not a robot skill).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import numpy.typing as npt

from bot.sim.raycast import cast_rays
from bot.world import World
from botlab.types import Pose2D

WEST_X_M = 7.0
EAST_X_M = 37.0
CENTRE_X_M = 22.0
SOUTH_Y_M = 7.0
NORTH_Y_M = 27.0
START_XY_M = (7.0, 10.0)

FIGURE_EIGHT_M: tuple[tuple[float, float], ...] = (
    START_XY_M,
    (WEST_X_M, NORTH_Y_M),
    (CENTRE_X_M, NORTH_Y_M),
    (CENTRE_X_M, SOUTH_Y_M),
    (EAST_X_M, SOUTH_Y_M),
    (EAST_X_M, NORTH_Y_M),
    (CENTRE_X_M, NORTH_Y_M),
    (CENTRE_X_M, SOUTH_Y_M),
    (WEST_X_M, SOUTH_Y_M),
    START_XY_M,
)
"""Corner points of one figure eight, m (start and end at the start pose)."""


def figure_eights(laps: int = 2, spacing_m: float = 0.25) -> list[tuple[float, float]]:
    """Waypoints (m) of `laps` figure eights, one every `spacing_m` along the corridors."""
    corners = list(FIGURE_EIGHT_M)
    for _ in range(laps - 1):
        corners += list(FIGURE_EIGHT_M[1:])
    route = [corners[0]]
    for a, b in itertools.pairwise(corners):
        steps = max(1, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / spacing_m))
        route += [
            (a[0] + (b[0] - a[0]) * k / steps, a[1] + (b[1] - a[1]) * k / steps)
            for k in range(1, steps + 1)
        ]
    return route


def route_length_m(route: list[tuple[float, float]]) -> float:
    """Length of a waypoint route, m."""
    return sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(route))


def fan_ranges(
    world: World,
    pose: Pose2D,
    *,
    beams: int = 361,
    max_range_m: float = 30.0,
    noise_m: float = 0.01,
    no_return_m: float = 81.9,
    rng: np.random.Generator | None = None,
) -> npt.NDArray[np.float64]:
    """A SICK-like laser for CARMEN logs of a sim world: `beams` over the 180° ahead of
    `pose` (true pose), Gaussian range noise, `no_return_m` where nothing is within range."""
    solid = np.ascontiguousarray(world.occupied, dtype=np.uint8)
    angles = np.linspace(-math.pi / 2, math.pi / 2, beams) + pose.theta
    ranges = cast_rays(
        solid,
        world.origin_x_m,
        world.origin_y_m,
        world.resolution_m,
        np.full(beams, pose.x),
        np.full(beams, pose.y),
        angles,
        max_range_m,
    )
    noise = (rng or np.random.default_rng(0)).normal(0.0, noise_m, beams)
    return np.where(np.isfinite(ranges), ranges + noise, no_return_m)
