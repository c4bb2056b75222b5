"""The simulated RPLIDAR A1 against the world's geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bot.sim import FakeBot, SimConfig
from bot.sim.raycast import cast_rays, cast_rays_python
from bot.world import World, load_world
from botlab.types import LidarScan, Pose2D


@pytest.fixture(scope="module")
def square() -> World:
    return load_world("square")


def first_scan(world: World, start: Pose2D | None = None, seed: int = 0) -> LidarScan:
    return FakeBot(world, seed=seed, start=start).advance(0.13).scans[0]


def range_at(scan: LidarScan, theta_deg: float) -> float:
    i = int(np.argmin(np.abs(scan.thetas_rad - math.radians(theta_deg))))
    return float(scan.ranges_m[i])


def test_scan_layout_is_the_mbot_convention(square: World) -> None:
    scan = first_scan(square)
    assert len(scan) == 360
    assert np.all(np.diff(scan.thetas_rad) > 0)  # ascending, CCW
    assert scan.thetas_rad[0] > 0.0
    assert scan.thetas_rad[-1] == pytest.approx(2 * math.pi)  # sensor angle 0 becomes 2π
    assert scan.times_s.min() >= 0.0 and scan.times_s.max() <= scan.t  # t: end of the turn
    assert np.ptp(scan.times_s) == pytest.approx(0.125, abs=0.002)


def test_ranges_match_walls_at_known_distances(square: World) -> None:
    # Room 0 … 3 m square, robot at (1, 1) facing +x: walls 2 m ahead and left, 1 m behind, right.
    scan = first_scan(square, Pose2D(1.0, 1.0, 0.0))
    expected = {
        10.0: 2.0 / math.cos(math.radians(10.0)),
        90.0: 2.0,
        180.0: 1.0,
        270.0: 1.0,
        360.0: 2.0,
    }
    good = 0
    for theta_deg, distance in expected.items():
        r = range_at(scan, theta_deg)
        if r == 0.0:  # a dropout
            continue
        good += 1
        assert r == pytest.approx(distance, abs=0.03)
    assert good >= 4
    # Diagonal to the corner (3, 3): 2√2 m.
    assert range_at(scan, 45.0) in (0.0, pytest.approx(2 * math.sqrt(2), abs=0.06))


def test_ranges_follow_a_rotated_robot(square: World) -> None:
    scan = first_scan(square, Pose2D(1.0, 1.0, math.pi / 2))  # facing +y: wall 2 m ahead
    ahead = [range_at(scan, d) for d in (1.0, 2.0, 3.0, 358.0, 359.0)]
    assert np.median([r for r in ahead if r > 0]) == pytest.approx(2.0, abs=0.03)
    behind = [range_at(scan, d) for d in (178.0, 179.0, 181.0, 182.0)]
    assert np.median([r for r in behind if r > 0]) == pytest.approx(1.0, abs=0.03)


def test_range_noise_is_small_and_unbiased(square: World) -> None:
    scans = FakeBot(square, seed=3, start=Pose2D(1.0, 1.0, 0.0)).advance(2.0).scans
    behind = np.array([range_at(s, 180.0) for s in scans])
    behind = behind[behind > 0]
    assert behind.mean() == pytest.approx(1.0, abs=0.005)
    assert 0.001 < behind.std() < 0.02


def test_no_return_is_zero_out_of_range(square: World) -> None:
    empty = load_world("empty")  # the map edge is 7 m away: beyond the 6 m range
    scan = first_scan(empty)
    assert np.all(scan.ranges_m == 0.0)
    assert np.all(scan.intensities == 0.0)


def test_dropouts_are_reported_as_zero(square: World) -> None:
    scans = FakeBot(square, seed=0).advance(5.0).scans
    ranges = np.concatenate([s.ranges_m for s in scans])
    share = np.mean(ranges == 0.0)
    assert 0.005 < share < 0.05  # 2 % dropouts configured; every beam here has a wall in range
    assert np.all((ranges == 0.0) | (ranges >= 0.15))


def test_too_close_is_zero(square: World) -> None:
    scan = first_scan(square, Pose2D(2.9, 1.5, 0.0))  # the wall is 0.1 m ahead
    assert range_at(scan, 360.0) == 0.0
    assert range_at(scan, 180.0) == pytest.approx(2.9, abs=0.06) or range_at(scan, 180.0) == 0.0


def test_scan_rate_is_8_hz(square: World) -> None:
    bot = FakeBot(square, seed=0)
    scans = bot.advance(10.0).scans
    assert len(scans) == 80
    assert np.allclose(np.diff([s.t for s in scans]), 0.125)


def test_scans_are_skewed_by_motion(square: World) -> None:
    """While spinning, each beam is cast from the pose at its own time."""
    bot = FakeBot(square, seed=0, start=Pose2D(1.5, 1.5, 0.0))
    bot.command_velocity(0.0, 6.0)
    out = bot.advance(1.0)
    bot.command_velocity(0.0, 6.0)
    out = bot.advance(0.25)
    scan = out.scans[-1]
    truth_t = np.array([p.t for p in out.truth])
    truth_th = np.unwrap([p.theta for p in out.truth])
    beam_heading = np.interp(scan.times_s, truth_t, truth_th)
    end_heading = np.interp(scan.t, truth_t, truth_th)
    ok = scan.ranges_m > 0

    def off_wall(headings: np.ndarray) -> float:
        angle = headings[ok] + scan.thetas_rad[ok]
        x = 1.5 + scan.ranges_m[ok] * np.cos(angle)
        y = 1.5 + scan.ranges_m[ok] * np.sin(angle)
        to_wall = np.minimum.reduce([np.abs(x), np.abs(3 - x), np.abs(y), np.abs(3 - y)])
        return float(np.median(to_wall))

    assert off_wall(beam_heading) < 0.02  # per-beam poses put the points on the walls
    assert off_wall(np.full(len(scan), end_heading)) > 3 * off_wall(beam_heading)


def test_numba_and_python_casters_agree(square: World) -> None:
    rng = np.random.default_rng(0)
    solid = square.occupied.astype(np.uint8)
    xs = rng.uniform(0.1, 2.9, 200)
    ys = rng.uniform(0.1, 2.9, 200)
    angles = rng.uniform(-math.pi, math.pi, 200)
    args = (solid, square.origin_x_m, square.origin_y_m, square.resolution_m, xs, ys, angles, 6.0)
    fast = cast_rays(*args)
    slow = cast_rays_python(*args)
    np.testing.assert_allclose(fast, slow)
    # Each hit is on the room's inner walls (0 … 3 m).
    hx, hy = xs + fast * np.cos(angles), ys + fast * np.sin(angles)
    to_wall = np.minimum.reduce([np.abs(hx), np.abs(3 - hx), np.abs(hy), np.abs(3 - hy)])
    assert np.all(to_wall < 0.03)


def test_lidar_mount_offset_is_applied(square: World) -> None:
    from dataclasses import replace

    cfg = SimConfig()
    cfg = replace(cfg, lidar=replace(cfg.lidar, mount_x_m=0.1, dropout_probability=0.0))
    scan = FakeBot(square, seed=0, config=cfg, start=Pose2D(1.0, 1.0, 0.0)).advance(0.13).scans[0]
    assert range_at(scan, 360.0) == pytest.approx(1.9, abs=0.03)
    assert range_at(scan, 180.0) == pytest.approx(1.1, abs=0.03)
