"""What the robot (fake or real MBot) publishes and obeys."""

from __future__ import annotations

import botlab.codec.geometry  # noqa: F401 - nested Pose2D fields need its codec first
from botlab.codec.core import Codec, mirror, register, s_to_us, us_to_s
from botlab.messages import (
    BotTime,
    EncoderReading,
    ImuReading,
    MotionCommand,
    MotionStatus,
    MotorPwm,
    MotorVelocities,
    OdometryCalibration,
    OdometryStatus,
    PidGains,
    SimStatus,
    WheelGains,
    WheelTelemetry,
)
from lcmtypes import (
    mbot_encoders_t,
    mbot_imu_t,
    mbot_motor_pwm_t,
    mbot_motor_vel_t,
    motion_cmd_t,
    motion_status_t,
    odometry_config_t,
    odometry_status_t,
    pid_gains_t,
    sim_status_t,
    timestamp_t,
    wheel_telemetry_t,
)


def _pair(values: list[float]) -> tuple[float, float]:
    return float(values[0]), float(values[1])


def encoders_to_lcm(enc: EncoderReading) -> mbot_encoders_t:
    msg = mbot_encoders_t()
    msg.utime = s_to_us(enc.t)
    msg.ticks = [enc.ticks_left, enc.ticks_right, 0]
    msg.delta_ticks = [enc.delta_left, enc.delta_right, 0]
    msg.delta_time = s_to_us(enc.dt_s)
    return msg


def encoders_from_lcm(msg: mbot_encoders_t) -> EncoderReading:
    return EncoderReading(
        us_to_s(msg.utime),
        int(msg.ticks[0]),
        int(msg.ticks[1]),
        int(msg.delta_ticks[0]),
        int(msg.delta_ticks[1]),
        us_to_s(msg.delta_time),
    )


def motor_velocities_to_lcm(vel: MotorVelocities) -> mbot_motor_vel_t:
    msg = mbot_motor_vel_t()
    msg.utime = s_to_us(vel.t)
    msg.velocity = [vel.left_rad_s, vel.right_rad_s, 0.0]
    return msg


def motor_velocities_from_lcm(msg: mbot_motor_vel_t) -> MotorVelocities:
    return MotorVelocities(us_to_s(msg.utime), *_pair(msg.velocity))


def motor_pwm_to_lcm(pwm: MotorPwm) -> mbot_motor_pwm_t:
    msg = mbot_motor_pwm_t()
    msg.utime = s_to_us(pwm.t)
    msg.pwm = [pwm.left, pwm.right, 0.0]
    return msg


def motor_pwm_from_lcm(msg: mbot_motor_pwm_t) -> MotorPwm:
    return MotorPwm(us_to_s(msg.utime), *_pair(msg.pwm))


_GAIN_FIELDS = ("kp", "ki", "kd", "trim", "integral_limit")


def pid_gains_to_lcm(gains: PidGains) -> pid_gains_t:
    msg = pid_gains_t()
    msg.utime = s_to_us(gains.t)
    for name in _GAIN_FIELDS:
        setattr(msg, name, [float(getattr(w, name)) for w in (gains.left, gains.right)])
    return msg


def pid_gains_from_lcm(msg: pid_gains_t) -> PidGains:
    left, right = (
        WheelGains(**{name: float(getattr(msg, name)[i]) for name in _GAIN_FIELDS}) for i in (0, 1)
    )
    return PidGains(left, right, us_to_s(msg.utime))


BOT_TIME = mirror(timestamp_t, BotTime)
ENCODERS = register(
    Codec(
        mbot_encoders_t,
        EncoderReading,
        encoders_to_lcm,
        encoders_from_lcm,
        unused=("ticks[2]", "delta_ticks[2]"),
    )
)
IMU = mirror(
    mbot_imu_t,
    ImuReading,
    renames={
        "gyro_rad_s": "gyro",
        "accel_m_s2": "accel",
        "mag_ut": "mag",
        "angles_rpy_rad": "angles_rpy",
        "temp_c": "temp",
    },
)
MOTOR_VELOCITIES = register(
    Codec(
        mbot_motor_vel_t,
        MotorVelocities,
        motor_velocities_to_lcm,
        motor_velocities_from_lcm,
        unused=("velocity[2]",),
    )
)
MOTOR_PWM = register(
    Codec(mbot_motor_pwm_t, MotorPwm, motor_pwm_to_lcm, motor_pwm_from_lcm, unused=("pwm[2]",))
)
WHEEL_TELEMETRY = mirror(wheel_telemetry_t, WheelTelemetry, renames={"duty": "command"})
PID_GAINS = register(Codec(pid_gains_t, PidGains, pid_gains_to_lcm, pid_gains_from_lcm))
MOTION_CMD = mirror(motion_cmd_t, MotionCommand)
MOTION_STATUS = mirror(motion_status_t, MotionStatus)
ODOMETRY_CALIBRATION = mirror(odometry_config_t, OdometryCalibration)
ODOMETRY_STATUS = mirror(odometry_status_t, OdometryStatus)
SIM_STATUS = mirror(sim_status_t, SimStatus)
