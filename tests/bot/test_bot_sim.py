"""The simulated bot's physics, sensors and clock."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from bot.sim import FakeBot, SimConfig
from bot.sim.physics import clearance_map
from bot.world import World, load_world
from botlab.types import Pose2D


@pytest.fixture(scope="module")
def square() -> World:
    return load_world("square")


@pytest.fixture(scope="module")
def maze() -> World:
    return load_world("maze")


def drive_pattern(bot: FakeBot) -> None:
    for k in range(8):
        bot.command_velocity(0.25, 1.5 if k % 3 == 0 else -0.5)
        bot.advance(0.25)


def test_same_seed_same_run(maze: World) -> None:
    runs = []
    for _ in range(2):
        bot = FakeBot(maze, seed=7)
        out = bot.advance(0.5)
        for k in range(8):
            bot.command_velocity(0.25, 1.5 if k % 3 == 0 else -0.5)
            out.extend(bot.advance(0.25))
        runs.append(out)
    a, b = runs
    assert a.truth == b.truth
    assert a.odometry == b.odometry
    assert a.encoders == b.encoders
    assert a.imu == b.imu
    assert len(a.scans) == len(b.scans) > 10
    for sa, sb in zip(a.scans, b.scans, strict=True):
        np.testing.assert_array_equal(sa.ranges_m, sb.ranges_m)
        np.testing.assert_array_equal(sa.times_s, sb.times_s)


def test_different_seeds_differ(maze: World) -> None:
    scans = [FakeBot(maze, seed=s).advance(0.5).scans[0].ranges_m for s in (1, 2)]
    assert not np.array_equal(scans[0], scans[1])


def test_clock_runs_in_whole_physics_steps(square: World) -> None:
    bot = FakeBot(square, seed=0)
    out = bot.advance(1.0)
    assert bot.t == pytest.approx(1.0)
    assert len(out.encoders) == 50  # 50 Hz control
    for _ in range(1000):
        bot.advance(0.001)  # smaller than one 5 ms step: still no drift
    assert bot.t == pytest.approx(2.0)
    times = [e.t for e in bot.advance(1.0).encoders]
    assert np.allclose(np.diff(times), 0.02)


def test_physics_rate_below_200_hz_is_refused(square: World) -> None:
    with pytest.raises(ValueError, match="physics_rate_hz"):
        FakeBot(square, config=SimConfig(physics_rate_hz=100.0))


def test_encoder_polarity_and_quantisation(square: World) -> None:
    bot = FakeBot(square, seed=0)
    out = bot.advance(0.5)
    for _ in range(10):
        bot.command_velocity(0.2, 0.0)
        out.extend(bot.advance(0.1))
    assert out.encoders[0].delta_left == 0
    last = out.encoders[-1]
    assert last.ticks_left > 0  # forward: the left raw count rises
    assert last.ticks_right < 0  # ... and the right raw count falls
    # 16 counts a motor turn × 30:1 = 480 counts a wheel turn, floor-quantised.
    left_rad, right_rad = bot.plant.wheel_angle_rad
    expected = (math.floor(left_rad * 480 / math.tau), -math.floor(right_rad * 480 / math.tau))
    assert bot.encoders.counts(bot.plant.wheel_angle_rad) == expected
    assert sum(e.delta_left for e in out.encoders) == last.ticks_left


def test_walls_stop_the_robot_and_count_collisions(square: World) -> None:
    bot = FakeBot(square, seed=0, start=Pose2D(2.5, 1.5, 0.0))
    clearance = clearance_map(square)
    radius = bot.config.plant.footprint_radius_m
    for _ in range(40):  # drive into the wall at x = 3 for 4 s
        bot.command_velocity(0.3, 0.0)
        out = bot.advance(0.1)
        for pose in out.truth:
            row, col = square.cell_of(pose.x, pose.y)
            assert clearance[row, col] >= radius - 1e-9
    assert bot.collisions == 1
    assert bot.plant.in_contact
    assert bot.true_pose.x < 3.0 - radius + 0.03
    # Encoders keep counting while the wheels spin against the wall (the wheels slip).
    assert out.encoders[-1].delta_left > 0
    # Backing off frees it; a second push is a second collision.
    for _ in range(10):
        bot.command_velocity(-0.2, 0.0)
        bot.advance(0.1)
    assert not bot.plant.in_contact
    for _ in range(20):
        bot.command_velocity(0.3, 0.0)
        bot.advance(0.1)
    assert bot.collisions == 2


def test_the_robot_never_leaves_the_maze(maze: World) -> None:
    bot = FakeBot(maze, seed=0)
    for k in range(60):
        bot.command_velocity(0.4, 3.0 if (k // 7) % 2 else -0.3)
        bot.advance(0.25)
    assert not maze.is_occupied_xy(bot.true_pose.x, bot.true_pose.y)
    assert bot.collisions > 0


def test_traction_limit_makes_wheels_slip(square: World) -> None:
    cfg = SimConfig()
    slippery = replace(cfg, plant=replace(cfg.plant, traction_accel_m_s2=0.2))
    bot = FakeBot(square, seed=0, config=slippery)
    bot.command_velocity(0.4, 0.0)
    bot.advance(0.3)
    rim = bot.plant.spin_rad_s[0] * bot.config.plant.wheel_diameter_left_m / 2
    assert rim > 2 * bot.plant.ground_m_s[0]  # the wheel turns faster than the ground moves


def test_gyro_has_bias_and_noise(square: World) -> None:
    bot = FakeBot(square, seed=0)
    out = bot.advance(4.0)
    rates = np.array([s.gyro_z_rad_s for s in out.imu[1:]])
    assert abs(rates.mean() - bot.imu.bias_rad_s) < 0.002
    assert abs(rates.mean()) > 0.003
    assert rates.std() > 0.001


def test_imu_reports_gravity_and_integrated_yaw(square: World) -> None:
    bot = FakeBot(square, seed=0)
    bot.advance(0.5)
    for _ in range(10):
        bot.command_velocity(0.0, 2.0)
        out = bot.advance(0.1)
    imu = out.imu[-1]
    assert imu.accel_m_s2[2] == pytest.approx(9.81, abs=0.3)
    assert imu.yaw_rad == pytest.approx(bot.true_pose.theta - square.start.theta, abs=0.1)


def test_odometry_frame_starts_at_origin_and_resets(square: World) -> None:
    bot = FakeBot(square, seed=0)
    bot.advance(0.2)
    assert bot.odometry_pose.x == 0.0 and bot.odometry_pose.y == 0.0
    bot.reset_odometry(Pose2D(1.0, -1.0, 0.5))
    bot.advance(0.1)
    assert bot.odometry_pose.x == pytest.approx(1.0)
    assert bot.odometry_pose.theta == pytest.approx(0.5)


def test_lidar_can_be_switched_off(square: World) -> None:
    bot = FakeBot(square, seed=0, config=SimConfig(lidar_enabled=False))
    assert bot.advance(1.0).scans == []


def test_advance_refuses_negative_time(square: World) -> None:
    with pytest.raises(ValueError, match="dt_s"):
        FakeBot(square).advance(-1.0)
