"""A collision-free scripted drive through a world, for tests that need a realistic run.

`plan_tour` lays a lattice of waypoints (spacing `spacing_m`, anchored at the start pose) over
the free space, links neighbours whose straight segment keeps the footprint clear of walls, and
walks the lattice depth-first from the start (backtracking included), so the tour is one
continuous path that visits every reachable lattice point. In the shipped maze the lattice
matches the maze cells (0.5 m, start in a cell centre). `drive_tour` follows the waypoints with
velocity commands: turn on the spot toward the next waypoint, then drive with heading correction.
It steers on the ground-truth pose by default (a test harness, not a robot skill); pass
`use_truth=False` to steer on the bot's own odometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bot.sim.fakebot import FakeBot, SimOutput
from bot.sim.physics import clearance_map
from bot.world import World
from botlab.types import Pose2D, wrap_angle


@dataclass(frozen=True)
class TourConfig:
    """Settings of the scripted drive.

    Attributes:
        spacing_m: Lattice spacing, m.
        clearance_m: Smallest wall clearance along every tour segment, m.
        speed_m_s: Cruise speed, m/s.
        turn_rate_rad_s: Turn-on-the-spot rate, rad/s.
        reach_m: A waypoint counts as reached within this distance, m.
        align_rad: Heading error above which the robot turns on the spot first, rad.
        heading_gain: Yaw rate per rad of heading error while driving, 1/s.
    """

    spacing_m: float = 0.5
    clearance_m: float = 0.1
    speed_m_s: float = 0.25
    turn_rate_rad_s: float = 2.0
    reach_m: float = 0.06
    align_rad: float = 0.25
    heading_gain: float = 3.0


def _segment_clear(
    clearance: np.ndarray, world: World, a: tuple[float, float], b: tuple[float, float], need: float
) -> bool:
    n = max(2, int(math.hypot(b[0] - a[0], b[1] - a[1]) / (world.resolution_m / 2)) + 1)
    for s in np.linspace(0.0, 1.0, n):
        row, col = world.cell_of(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]))
        if not (0 <= row < world.height and 0 <= col < world.width):
            return False
        if clearance[row, col] < need:
            return False
    return True


def plan_tour(
    world: World, start: Pose2D | None = None, config: TourConfig | None = None
) -> list[tuple[float, float]]:
    """Waypoints (x, y) in world metres of a depth-first walk over the free-space lattice."""
    cfg = config or TourConfig()
    start = start or world.start
    clearance = clearance_map(world)
    step = cfg.spacing_m

    def point(i: int, j: int) -> tuple[float, float]:
        return start.x + i * step, start.y + j * step

    seen = {(0, 0)}
    tour = [point(0, 0)]
    stack = [(0, 0)]
    while stack:
        i, j = stack[-1]
        here = point(i, j)
        for di, dj in ((1, 0), (0, 1), (-1, 0), (0, -1)):
            nxt = (i + di, j + dj)
            if nxt in seen:
                continue
            if _segment_clear(clearance, world, here, point(*nxt), cfg.clearance_m):
                seen.add(nxt)
                stack.append(nxt)
                tour.append(point(*nxt))
                break
        else:
            stack.pop()
            if stack:
                tour.append(point(*stack[-1]))
    return tour


def drive_tour(
    bot: FakeBot,
    waypoints: list[tuple[float, float]],
    duration_s: float,
    *,
    config: TourConfig | None = None,
    use_truth: bool = True,
) -> SimOutput:
    """Drive through `waypoints` (world frame) for `duration_s` of sim time; all output kept.

    With `use_truth=False` the waypoints are taken in the odometry frame (odometry starts at the
    origin, so subtract the start pose first) and the bot steers on its own estimate.
    """
    cfg = config or TourConfig()
    out = SimOutput()
    period = 1.0 / bot.config.onboard.control_rate_hz
    end = bot.t + duration_s
    index = 0
    while bot.t < end - 1e-9:
        pose = bot.true_pose if use_truth else bot.odometry_pose
        while index < len(waypoints) and _distance(pose, waypoints[index]) < cfg.reach_m:
            index += 1
        if index >= len(waypoints):
            bot.command_velocity(0.0, 0.0)
        else:
            bot.command_velocity(*_steer(pose, waypoints[index], cfg))
        out.extend(bot.advance(period))
    bot.command_velocity(0.0, 0.0)
    return out


def _distance(pose: Pose2D, target: tuple[float, float]) -> float:
    return math.hypot(target[0] - pose.x, target[1] - pose.y)


def _steer(pose: Pose2D, target: tuple[float, float], cfg: TourConfig) -> tuple[float, float]:
    bearing = math.atan2(target[1] - pose.y, target[0] - pose.x)
    error = wrap_angle(bearing - pose.theta)
    if abs(error) > cfg.align_rad:
        return 0.0, math.copysign(cfg.turn_rate_rad_s, error)
    speed = min(cfg.speed_m_s, 1.5 * _distance(pose, target) + 0.05)
    return speed, cfg.heading_gain * error
