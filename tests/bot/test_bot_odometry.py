"""Odometry and gyrodometry against hand-worked examples (MaeBot: 480 counts/turn, 32 mm, 80 mm)."""

from __future__ import annotations

import math

import pytest

from bot.odometry import Odometry, OdometryConfig
from botlab.messages import EncoderReading

# One count of a nominal 32 mm wheel: π · 0.032 / 480 m.
M_PER_TICK = math.pi * 0.032 / 480


def reading(left_raw: int, right_raw: int, dt_s: float = 1.0, t: float = 1.0) -> EncoderReading:
    return EncoderReading(t, left_raw, right_raw, left_raw, right_raw, dt_s)


def test_one_wheel_turn_forward_is_one_circumference() -> None:
    odo = Odometry()
    # Forward: left raw count rises, right raw count falls (mirrored motor).
    step = odo.update(reading(480, -480), gyro_z_rad_s=0.0)
    assert step.pose.x == pytest.approx(0.100531, abs=1e-6)  # π · 0.032
    assert step.pose.y == pytest.approx(0.0, abs=1e-12)
    assert step.pose.theta == pytest.approx(0.0, abs=1e-12)


def test_turn_on_the_spot() -> None:
    odo = Odometry(OdometryConfig(gyrodometry=False))
    # Left back 120 counts (raw −120), right forward 120 counts (raw −120).
    step = odo.update(reading(-120, -120), gyro_z_rad_s=0.0)
    # ΔD_R − ΔD_L = 2 · 120 · M_PER_TICK = 0.0502655 m; / 0.08 m = 0.628319 rad.
    assert step.dtheta_wheel_rad == pytest.approx(0.628319, abs=1e-6)
    assert step.pose.theta == pytest.approx(0.628319, abs=1e-6)
    assert step.pose.x == pytest.approx(0.0, abs=1e-12)
    assert step.pose.y == pytest.approx(0.0, abs=1e-12)


def test_arc_with_left_wheel_still() -> None:
    odo = Odometry(OdometryConfig(gyrodometry=False))
    step = odo.update(reading(0, -240), gyro_z_rad_s=0.0)
    # ΔD_R = 0.0502655, ΔD = 0.0251327, Δθ = 0.628319; x = ΔD cos(Δθ/2), y = ΔD sin(Δθ/2).
    assert step.pose.theta == pytest.approx(0.628319, abs=1e-6)
    assert step.pose.x == pytest.approx(0.0239027, abs=1e-6)
    assert step.pose.y == pytest.approx(0.0077665, abs=1e-6)


def test_calibration_factors_and_track_are_applied() -> None:
    odo = Odometry(OdometryConfig(c_left=1.1, c_right=0.9, track_m=0.1, gyrodometry=False))
    step = odo.update(reading(100, -100), gyro_z_rad_s=0.0)
    assert step.d_left_m == pytest.approx(1.1 * 100 * M_PER_TICK)
    assert step.d_right_m == pytest.approx(0.9 * 100 * M_PER_TICK)
    # (0.9 − 1.1) · 100 · M_PER_TICK / 0.1 = −0.0418879 rad
    assert step.dtheta_wheel_rad == pytest.approx(-0.0418879, abs=1e-6)


def test_gyrodometry_takes_the_gyro_when_wheels_disagree() -> None:
    odo = Odometry(OdometryConfig(gyrodometry=True, gyro_threshold_rad=0.01))
    # Wheels claim 0.628 rad (slipping on the spot); the gyro measured 0.3 rad/s for 1 s.
    step = odo.update(reading(-120, -120), gyro_z_rad_s=0.3)
    assert step.gyro_used
    assert step.pose.theta == pytest.approx(0.3)
    assert odo.gyro_switch_count == 1


def test_gyrodometry_keeps_the_wheels_within_threshold() -> None:
    odo = Odometry(OdometryConfig(gyrodometry=True, gyro_threshold_rad=0.01))
    step = odo.update(reading(-120, -120), gyro_z_rad_s=0.628319 + 0.005)
    assert not step.gyro_used
    assert step.pose.theta == pytest.approx(0.628319, abs=1e-6)


def test_wheels_only_ignores_the_gyro() -> None:
    odo = Odometry(OdometryConfig(gyrodometry=False))
    step = odo.update(reading(-120, -120), gyro_z_rad_s=0.3)
    assert not step.gyro_used
    assert step.pose.theta == pytest.approx(0.628319, abs=1e-6)


def test_gyro_bias_is_learnt_while_still_and_removed() -> None:
    odo = Odometry(OdometryConfig(still_time_s=0.3))
    bias = 0.02
    for k in range(1, 101):  # 2 s still at 50 Hz
        odo.update(reading(0, 0, dt_s=0.02, t=0.02 * k), gyro_z_rad_s=bias)
    assert odo.bias_calibrated
    assert odo.gyro_bias_rad_s == pytest.approx(bias, abs=1e-9)
    # A real 0.5 rad/s turn over 1 s, wheels slipping wildly: the gyro is taken, bias removed.
    step = odo.update(reading(-400, -400, dt_s=1.0, t=3.0), gyro_z_rad_s=0.5 + bias)
    assert step.gyro_used
    assert step.dtheta_gyro_rad == pytest.approx(0.5, abs=1e-9)


def test_bias_is_not_learnt_while_moving() -> None:
    odo = Odometry()
    for k in range(1, 101):
        odo.update(reading(10, -10, dt_s=0.02, t=0.02 * k), gyro_z_rad_s=0.3)
    assert not odo.bias_calibrated
    assert odo.gyro_bias_rad_s == 0.0


def test_reset_puts_the_estimate_at_the_given_pose() -> None:
    from botlab.types import Pose2D

    odo = Odometry()
    odo.update(reading(480, -480), gyro_z_rad_s=0.0)
    odo.reset(Pose2D(1.0, 2.0, math.pi / 2))
    step = odo.update(reading(480, -480, t=2.0), gyro_z_rad_s=0.0)
    assert step.pose.x == pytest.approx(1.0, abs=1e-9)
    assert step.pose.y == pytest.approx(2.0 + 0.100531, abs=1e-6)
