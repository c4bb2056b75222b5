"""The LIDAR collision monitor: swept-disc free distance, speed cap, obstacle memory."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab.types import Pose2D, Twist2D
from server.guidance.config import MonitorConfig
from server.guidance.monitor import (
    APPROACH_M,
    ObstacleMemory,
    free_distance_m,
    guard,
    safe_speed,
    scan_points,
    sweep_free_m,
)

CFG = MonitorConfig()
R = CFG.footprint_radius_m + CFG.collision_margin_m


def brute_force_free(points: np.ndarray, vx: float, wz: float, radius_m: float) -> float:
    """Walk the arc (at most half a turn, or 1 m) in 1 mm steps: the first step that brings a
    point closer than radius_m while closing in on it."""
    step, s = 1e-3, 0.0
    curvature = wz / vx
    sign = math.copysign(1.0, vx)
    r_max = math.pi / abs(curvature) if abs(curvature) > 1e-6 else 1.0
    prev = np.hypot(points[:, 0], points[:, 1])
    while s <= r_max:
        s += step
        a = curvature * s
        if abs(curvature) > 1e-6:
            x, y = math.sin(a) / curvature, (1 - math.cos(a)) / curvature
        else:
            x, y = s, 0.0
        d = np.hypot(points[:, 0] - sign * x, points[:, 1] - y)
        hit = (d < radius_m) & (d < prev)
        if hit.any():
            return s - step
        prev = d
    return math.inf


@pytest.mark.parametrize("vx, wz", [(0.3, 0.0), (0.3, 0.9), (0.2, -1.5), (-0.1, 0.4)])
def test_free_distance_matches_walking_the_arc(vx: float, wz: float) -> None:
    rng = np.random.default_rng(7)
    for _ in range(10):
        points = rng.uniform(-0.6, 0.6, size=(8, 2))
        exact = free_distance_m(points, vx, wz, R)
        walked = brute_force_free(points, vx, wz, R)
        horizon = min(math.pi * abs(vx / wz), 1.0) if wz else 1.0
        if walked > horizon - 5e-3:  # at the end of the arc walked: either is right
            assert math.isinf(exact) or exact > horizon - 5e-3
        else:
            assert exact == pytest.approx(walked, abs=2e-3)


def test_wall_ahead_and_behind() -> None:
    wall = np.array([(0.5, y) for y in np.linspace(-0.3, 0.3, 61)])
    assert free_distance_m(wall, 0.3, 0.0, R) == pytest.approx(0.5 - R, abs=1e-9)
    assert math.isinf(free_distance_m(wall, -0.1, 0.0, R)), "reversing away from it"
    assert free_distance_m(-wall, -0.1, 0.0, R) == pytest.approx(0.5 - R, abs=1e-9)
    assert math.isinf(free_distance_m(wall, 0.0, 1.0, R)), "turning in place is free"


def test_a_wall_alongside_within_the_margin_does_not_block_driving_along_it() -> None:
    # a path that starts next to a wall: closer than the margin, but never touching
    side = CFG.footprint_radius_m + 0.5 * (CFG.min_clearance_m + CFG.collision_margin_m)
    wall = np.array([(x, side) for x in np.linspace(-0.5, 1.0, 151)])
    assert math.isinf(sweep_free_m(wall, Twist2D(0.3, 0.0), CFG))
    assert sweep_free_m(wall, Twist2D(0.3, 1.0), CFG) < 0.1, "turning into it"
    # pushed to 2 mm from a wall: it may drive away from it at an angle, not along or into it
    touching = wall * (1.0, (CFG.footprint_radius_m + 0.002) / side)
    c, s = math.cos(0.25), math.sin(0.25)
    receding = touching @ np.array([[c, -s], [s, c]]).T  # the wall turned 14° away ahead
    assert math.isinf(sweep_free_m(receding, Twist2D(0.3, 0.0), CFG)), "drives away"
    assert math.isinf(sweep_free_m(touching, Twist2D(0.3, 0.0), CFG)), "or along it"
    closing = touching @ np.array([[c, s], [-s, c]]).T
    assert guard(Twist2D(0.3, 0.0), closing, CFG).blocked, "not into it"


def test_speed_is_capped_so_the_robot_stops_short_then_only_turns() -> None:
    wall = np.array([(d, y) for d in (0.2,) for y in np.linspace(-0.3, 0.3, 61)])
    far = guard(Twist2D(0.3, 0.2), wall, CFG)
    assert far.cmd == Twist2D(0.3, 0.2) and not far.blocked
    near = guard(Twist2D(0.3, 0.2), wall - (0.06, 0.0), CFG)
    assert 0.0 < near.cmd.vx < 0.3
    assert near.cmd.wz / near.cmd.vx == pytest.approx(0.2 / 0.3), "the same arc, slower"
    # from the capped speed, latency then braking fit in the free distance
    v = near.cmd.vx
    assert v * CFG.latency_s + v * v / (2 * CFG.decel_m_s2) <= near.free_m + 1e-9
    touching = guard(Twist2D(0.3, 0.2), wall - (0.2 - R - 0.001, 0.0), CFG)
    assert touching.blocked and touching.cmd.vx == 0.0 and touching.cmd.wz == 0.2
    assert guard(Twist2D(0.3, 0.2), None, CFG).cmd == Twist2D(0.3, 0.2), "no LIDAR"
    assert safe_speed(0.0, CFG) == 0.0 and math.isinf(safe_speed(math.inf, CFG))


def test_memory_keeps_points_still_while_the_robot_moves_and_forgets_them() -> None:
    # one beam straight ahead, 1 m, seen from the odometry origin
    beam_poses = np.zeros((1, 3))
    pts = scan_points(np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.zeros((2, 3)), CFG)
    assert pts.shape == (1, 2), "a 0 range is no return"
    memory = ObstacleMemory().add(pts, 0.0, Pose2D(), CFG)
    ahead = memory.in_body(Pose2D(0.4, 0.0, math.pi / 2), 2.0)
    assert ahead == pytest.approx(np.array([[0.0, -0.6]]))  # now to its right
    later = memory.add(
        scan_points(np.array([0.0]), np.array([0.0]), beam_poses, CFG), 2.0, Pose2D(), CFG
    )
    assert len(later.points) == 0, "forgotten after memory_s"
    # ... unless it is closer to the sensor than the LIDAR can see
    blind = memory.add(np.zeros((0, 2)), 5.0, Pose2D(0.9, 0.0, 0.0), CFG)
    assert len(blind.points) == 1


def test_creeping_into_a_wall_inside_the_margin_stops_short_of_it() -> None:
    # 1.5 cm from a wall, always commanded straight on at 4° into it: each step may lose a
    # little clearance, but it must not add up to a touch
    wall = np.array([(x, 0.07) for x in np.arange(-1.0, 3.0, 0.005)])
    x, y, theta = 0.0, 0.0, math.radians(4.0)
    for _ in range(400):
        c, s = math.cos(theta), math.sin(theta)
        rel = wall - (x, y)
        body = np.column_stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]])
        vx = guard(Twist2D(0.3, 0.0), body, CFG).cmd.vx
        x, y = x + vx * 0.05 * c, y + vx * 0.05 * s
    assert 0.07 - y >= CFG.footprint_radius_m + APPROACH_M - 1e-3
