"""On-board control under the simulated physics: PID, motion commands, watchdog, slip."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from bot.motion import body_to_wheels, wheels_to_body
from bot.odometry import Odometry, OdometryConfig
from bot.pid import WheelPid
from bot.sim import FakeBot, SimConfig, SimOutput
from bot.world import World, load_world
from botlab.codes import MotionState
from botlab.messages import PidGains, WheelGains
from botlab.types import wrap_angle


@pytest.fixture(scope="module")
def square() -> World:
    return load_world("square")


def settled_bot(world: World, seed: int = 0, config: SimConfig | None = None) -> FakeBot:
    bot = FakeBot(world, seed=seed, config=config)
    bot.advance(1.0)  # stand still first: the odometry learns the gyro bias
    return bot


def test_motor_mismatch_is_real(square: World) -> None:
    """Same duty on both motors drives a curve: the controller has something to correct."""
    p = SimConfig().plant
    assert p.motor_gain_left_rad_s != p.motor_gain_right_rad_s
    assert p.deadband_left != p.deadband_right
    assert p.wheel_diameter_left_m != p.wheel_diameter_right_m
    assert p.track_m != OdometryConfig().track_m


def test_one_metre_straight_ends_within_6_cm_of_the_line(square: World) -> None:
    bot = settled_bot(square)
    start = bot.true_pose
    bot.command_motion("forward", 1.0)
    bot.run_motion(timeout_s=20.0)
    assert bot.motion_status.state == MotionState.DONE
    end = bot.true_pose.relative_to(start)
    assert abs(end.y) <= 0.06
    assert end.x == pytest.approx(1.0, abs=0.06)
    assert bot.odometry_pose.x == pytest.approx(1.0, abs=0.05)  # the seed's 5 cm tolerance


@pytest.mark.parametrize("angle_deg", [90.0, -90.0])
def test_turn_ends_within_one_degree_on_odometry(square: World, angle_deg: float) -> None:
    bot = settled_bot(square)
    theta0 = bot.odometry_pose.theta
    bot.command_motion("turn", math.radians(angle_deg))
    bot.run_motion(timeout_s=20.0)
    assert bot.motion_status.state == MotionState.DONE
    turned = wrap_angle(bot.odometry_pose.theta - theta0)
    assert math.degrees(turned) == pytest.approx(angle_deg, abs=1.0)


def test_calibrated_turn_is_within_one_degree_of_truth(square: World) -> None:
    """With the true geometry as calibration, the robot really turns 90° ± 1°."""
    bot = settled_bot(square)
    p = bot.config.plant
    bot.configure_odometry(
        c_left=p.wheel_diameter_left_m / 0.032,
        c_right=p.wheel_diameter_right_m / 0.032,
        track_m=p.track_m,
    )
    theta0 = bot.true_pose.theta
    bot.command_motion("turn", math.pi / 2)
    bot.run_motion(timeout_s=20.0)
    assert math.degrees(wrap_angle(bot.true_pose.theta - theta0)) == pytest.approx(90.0, abs=1.0)


def test_uncalibrated_track_makes_turns_fall_short(square: World) -> None:
    """The true track is wider than the nominal 80 mm: calibration has something to find."""
    bot = settled_bot(square)
    theta0 = bot.true_pose.theta
    bot.command_motion("turn", math.pi / 2)
    bot.run_motion(timeout_s=20.0)
    true_deg = math.degrees(wrap_angle(bot.true_pose.theta - theta0))
    assert 80.0 < true_deg < 89.5


def test_stop_command_aborts_a_motion(square: World) -> None:
    bot = settled_bot(square)
    bot.command_motion("forward", 1.0)
    bot.advance(1.0)
    bot.stop()
    assert bot.motion_status.state != MotionState.ACTIVE
    bot.advance(1.0)
    x = bot.true_pose.x
    bot.advance(1.0)
    assert bot.true_pose.x == pytest.approx(x, abs=1e-4)


def test_watchdog_stops_the_bot_without_commands(square: World) -> None:
    bot = settled_bot(square)
    bot.command_velocity(0.2, 0.0)
    bot.advance(0.4)
    moving_x = bot.true_pose.x
    out = bot.advance(1.6)  # no command for 2 s > 0.5 s watchdog
    assert bot.onboard.watchdog_tripped
    assert bot.true_pose.x > moving_x  # it did drive until the watchdog
    x = bot.true_pose.x
    bot.advance(1.0)
    assert bot.true_pose.x == pytest.approx(x, abs=1e-4)
    assert out.telemetry[-1].duty == (0.0, 0.0)


def test_commands_keep_the_watchdog_fed(square: World) -> None:
    bot = settled_bot(square)
    for _ in range(20):  # 2 s of commands at 10 Hz
        bot.command_velocity(0.2, 0.0)
        bot.advance(0.1)
    assert not bot.onboard.watchdog_tripped
    assert bot.true_pose.x - square.start.x > 0.3


def test_watchdog_timeout_is_configurable(square: World) -> None:
    cfg = SimConfig()
    cfg = replace(cfg, onboard=replace(cfg.onboard, watchdog_timeout_s=2.0))
    bot = settled_bot(square, config=cfg)
    bot.command_velocity(0.1, 0.0)
    bot.advance(1.5)
    assert not bot.onboard.watchdog_tripped
    bot.advance(1.0)
    assert bot.onboard.watchdog_tripped


def test_pid_tracks_a_speed_step_on_both_wheels(square: World) -> None:
    bot = settled_bot(square)
    out = SimOutput()
    for _ in range(15):
        bot.command_velocity(0.2, 0.0)
        out.extend(bot.advance(0.1))
    last = out.telemetry[-10:]
    for wheel in (0, 1):
        mean = sum(t.measured_m_s[wheel] for t in last) / len(last)
        assert mean == pytest.approx(0.2, abs=0.01)
    # Different motors need different duties for the same speed.
    assert abs(last[-1].duty[0] - last[-1].duty[1]) > 0.02


def test_gains_change_at_run_time(square: World) -> None:
    bot = settled_bot(square)
    soft = WheelGains(kp=0.0, ki=0.0, kd=0.0, trim=0.25, integral_limit=0.0)
    bot.set_gains(PidGains(soft, soft))
    assert bot.gains.left.trim == 0.25
    for _ in range(10):
        bot.command_velocity(0.2, 0.0)
        out = bot.advance(0.1)
    # Trim 0.25 alone gives duty 0.05, inside both deadbands: the wheels do not turn.
    assert out.telemetry[-1].duty[0] == pytest.approx(0.05)
    assert abs(out.telemetry[-1].measured_m_s[0]) < 0.01


def test_pid_integral_is_clamped() -> None:
    pid = WheelPid(WheelGains(kp=0.0, ki=100.0, trim=0.0, integral_limit=0.3))
    for _ in range(500):
        duty = pid.update(0.5, 0.0, 0.02)
    assert pid.integral_duty == pytest.approx(0.3)
    assert duty == pytest.approx(0.3)


def test_pid_does_not_wind_up_in_saturation() -> None:
    pid = WheelPid(WheelGains(kp=5.0, ki=10.0, trim=1.0, integral_limit=10.0))
    for _ in range(200):
        assert pid.update(0.9, 0.0, 0.02) == 1.0
    # Integration stopped at saturation: once the wheel reaches its speed the duty recovers.
    assert pid.integral_duty < 0.5


def test_pid_lets_go_when_stopped() -> None:
    pid = WheelPid(WheelGains())
    pid.update(0.3, 0.1, 0.02)
    assert pid.update(0.0, 0.1, 0.02) < 0.0  # brakes while still rolling
    assert pid.update(0.0, 0.0, 0.02) == 0.0
    assert pid.integral_duty == 0.0


def test_body_and_wheel_speeds_round_trip() -> None:
    left, right = body_to_wheels(0.3, 1.5, 0.08)
    assert (left, right) == pytest.approx((0.24, 0.36))
    assert wheels_to_body(left, right, 0.08) == pytest.approx((0.3, 1.5))


def _heading_error(odo_theta: float, truth_theta: float) -> float:
    return abs(wrap_angle(odo_theta - truth_theta))


def test_gyrodometry_beats_wheels_only_under_slip(square: World) -> None:
    """Low traction + hard turns: the wheels slip, the gyro does not."""
    cfg = SimConfig()
    cfg = replace(cfg, plant=replace(cfg.plant, traction_accel_m_s2=0.3))
    bot = FakeBot(square, seed=3, config=cfg)
    out = bot.advance(2.0)
    for k in range(6):
        bot.command_velocity(0.0, 8.0 if k % 2 == 0 else -8.0)
        out.extend(bot.advance(0.4))
        bot.command_velocity(0.15, 0.0)
        out.extend(bot.advance(0.4))
    bot.command_velocity(0.0, 0.0)
    out.extend(bot.advance(1.0))
    wheels = Odometry(OdometryConfig(gyrodometry=False))
    gyro = Odometry(OdometryConfig(gyrodometry=True))
    for enc, imu in zip(out.encoders, out.imu, strict=True):
        wheels.update(enc, imu.gyro_z_rad_s)
        gyro.update(enc, imu.gyro_z_rad_s)
    truth_dtheta = out.truth[-1].theta - square.start.theta
    wheel_err = _heading_error(wheels.pose.theta, truth_dtheta)
    gyro_err = _heading_error(gyro.pose.theta, truth_dtheta)
    assert gyro.gyro_switch_count > 0
    assert gyro_err < 0.5 * wheel_err
    assert wheel_err > 0.2  # the slip really was induced


def test_gyro_bias_estimate_matches_the_simulated_bias(square: World) -> None:
    bot = FakeBot(square, seed=5)
    bot.advance(3.0)
    status = bot.odometry_status
    assert status.bias_calibrated
    assert abs(bot.imu.bias_rad_s) > 0.003  # there is a bias to find
    assert status.gyro_bias_rad_s == pytest.approx(bot.imu.bias_rad_s, abs=0.002)
