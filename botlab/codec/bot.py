"""What the robot (fake or real MBot) publishes and obeys."""

from __future__ import annotations

from botlab.codec.core import Codec, register, s_to_us, us_to_s
from botlab.codec.geometry import pose_from_lcm, pose_to_lcm
from botlab.codes import MotionKind, MotionState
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


def _floats(values: list[float]) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def bot_time_to_lcm(stamp: BotTime) -> timestamp_t:
    msg = timestamp_t()
    msg.utime = s_to_us(stamp.t)
    return msg


def bot_time_from_lcm(msg: timestamp_t) -> BotTime:
    return BotTime(us_to_s(msg.utime))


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


def imu_to_lcm(imu: ImuReading) -> mbot_imu_t:
    msg = mbot_imu_t()
    msg.utime = s_to_us(imu.t)
    msg.gyro = list(imu.gyro_rad_s)
    msg.accel = list(imu.accel_m_s2)
    msg.mag = list(imu.mag_ut)
    msg.angles_rpy = list(imu.angles_rpy_rad)
    msg.angles_quat = list(imu.angles_quat)
    msg.temp = imu.temp_c
    return msg


def imu_from_lcm(msg: mbot_imu_t) -> ImuReading:
    gyro, accel, mag, rpy = (_floats(v) for v in (msg.gyro, msg.accel, msg.mag, msg.angles_rpy))
    quat = _floats(msg.angles_quat)
    return ImuReading(
        us_to_s(msg.utime),
        (gyro[0], gyro[1], gyro[2]),
        (accel[0], accel[1], accel[2]),
        (mag[0], mag[1], mag[2]),
        (rpy[0], rpy[1], rpy[2]),
        (quat[0], quat[1], quat[2], quat[3]),
        float(msg.temp),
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


def telemetry_to_lcm(tel: WheelTelemetry) -> wheel_telemetry_t:
    msg = wheel_telemetry_t()
    msg.utime = s_to_us(tel.t)
    msg.setpoint_m_s = list(tel.setpoint_m_s)
    msg.measured_m_s = list(tel.measured_m_s)
    msg.command = list(tel.duty)
    msg.integrator = list(tel.integrator)
    return msg


def telemetry_from_lcm(msg: wheel_telemetry_t) -> WheelTelemetry:
    return WheelTelemetry(
        us_to_s(msg.utime),
        _pair(msg.setpoint_m_s),
        _pair(msg.measured_m_s),
        _pair(msg.command),
        _pair(msg.integrator),
    )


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


def motion_cmd_to_lcm(cmd: MotionCommand) -> motion_cmd_t:
    msg = motion_cmd_t()
    msg.utime = s_to_us(cmd.t)
    msg.id, msg.kind = cmd.id, int(cmd.kind)
    msg.distance_m, msg.angle_rad = cmd.distance_m, cmd.angle_rad
    msg.speed, msg.tolerance = cmd.speed, cmd.tolerance
    return msg


def motion_cmd_from_lcm(msg: motion_cmd_t) -> MotionCommand:
    return MotionCommand(
        MotionKind(msg.kind),
        float(msg.distance_m),
        float(msg.angle_rad),
        float(msg.speed),
        float(msg.tolerance),
        int(msg.id),
        us_to_s(msg.utime),
    )


def motion_status_to_lcm(status: MotionStatus) -> motion_status_t:
    msg = motion_status_t()
    msg.utime = s_to_us(status.t)
    msg.id, msg.kind, msg.state = status.id, int(status.kind), int(status.state)
    msg.progress, msg.remaining = status.progress, status.remaining
    return msg


def motion_status_from_lcm(msg: motion_status_t) -> MotionStatus:
    return MotionStatus(
        us_to_s(msg.utime),
        int(msg.id),
        MotionKind(msg.kind),
        MotionState(msg.state),
        float(msg.progress),
        float(msg.remaining),
    )


def odometry_calibration_to_lcm(cal: OdometryCalibration) -> odometry_config_t:
    msg = odometry_config_t()
    msg.utime = s_to_us(cal.t)
    msg.c_left, msg.c_right, msg.track_m = cal.c_left, cal.c_right, cal.track_m
    msg.gyrodometry_enabled = bool(cal.gyrodometry_enabled)
    msg.gyro_threshold_rad = cal.gyro_threshold_rad
    return msg


def odometry_calibration_from_lcm(msg: odometry_config_t) -> OdometryCalibration:
    return OdometryCalibration(
        float(msg.c_left),
        float(msg.c_right),
        float(msg.track_m),
        bool(msg.gyrodometry_enabled),
        float(msg.gyro_threshold_rad),
        us_to_s(msg.utime),
    )


def odometry_status_to_lcm(status: OdometryStatus) -> odometry_status_t:
    msg = odometry_status_t()
    msg.utime = s_to_us(status.t)
    msg.gyrodometry_enabled = status.gyrodometry_enabled
    msg.gyro_used = status.gyro_used
    msg.gyro_switch_count = status.gyro_switch_count
    msg.gyro_bias_rad_s = status.gyro_bias_rad_s
    msg.bias_calibrated = status.bias_calibrated
    msg.c_left, msg.c_right, msg.track_m = status.c_left, status.c_right, status.track_m
    msg.gyro_threshold_rad = status.gyro_threshold_rad
    return msg


def odometry_status_from_lcm(msg: odometry_status_t) -> OdometryStatus:
    return OdometryStatus(
        us_to_s(msg.utime),
        bool(msg.gyrodometry_enabled),
        bool(msg.gyro_used),
        int(msg.gyro_switch_count),
        float(msg.gyro_bias_rad_s),
        bool(msg.bias_calibrated),
        float(msg.c_left),
        float(msg.c_right),
        float(msg.track_m),
        float(msg.gyro_threshold_rad),
    )


def sim_status_to_lcm(status: SimStatus) -> sim_status_t:
    msg = sim_status_t()
    msg.utime = s_to_us(status.t)
    msg.world = status.world
    msg.start = pose_to_lcm(status.start)
    msg.collisions = status.collisions
    msg.speed_factor = status.speed_factor
    return msg


def sim_status_from_lcm(msg: sim_status_t) -> SimStatus:
    return SimStatus(
        us_to_s(msg.utime),
        str(msg.world),
        pose_from_lcm(msg.start),
        int(msg.collisions),
        float(msg.speed_factor),
    )


BOT_TIME = register(Codec(timestamp_t, BotTime, bot_time_to_lcm, bot_time_from_lcm))
ENCODERS = register(
    Codec(
        mbot_encoders_t,
        EncoderReading,
        encoders_to_lcm,
        encoders_from_lcm,
        unused=("ticks[2]", "delta_ticks[2]"),
    )
)
IMU = register(Codec(mbot_imu_t, ImuReading, imu_to_lcm, imu_from_lcm))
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
WHEEL_TELEMETRY = register(
    Codec(wheel_telemetry_t, WheelTelemetry, telemetry_to_lcm, telemetry_from_lcm)
)
PID_GAINS = register(Codec(pid_gains_t, PidGains, pid_gains_to_lcm, pid_gains_from_lcm))
MOTION_CMD = register(Codec(motion_cmd_t, MotionCommand, motion_cmd_to_lcm, motion_cmd_from_lcm))
MOTION_STATUS = register(
    Codec(motion_status_t, MotionStatus, motion_status_to_lcm, motion_status_from_lcm)
)
ODOMETRY_CALIBRATION = register(
    Codec(
        odometry_config_t,
        OdometryCalibration,
        odometry_calibration_to_lcm,
        odometry_calibration_from_lcm,
    )
)
ODOMETRY_STATUS = register(
    Codec(odometry_status_t, OdometryStatus, odometry_status_to_lcm, odometry_status_from_lcm)
)
SIM_STATUS = register(Codec(sim_status_t, SimStatus, sim_status_to_lcm, sim_status_from_lcm))
