"""Plain records the fake bot produces at its control rate (what its LCM messages carry).

Wheel index 0 is left, 1 right. Times are sim-clock seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


@dataclass(frozen=True)
class EncoderReading:
    """Raw quadrature counts, as on `MBOT_ENCODERS` (no polarity applied).

    On the fake bot, driving forward raises the left count and lowers the right one (the motors
    are mirror images).

    Attributes:
        t: Time of the reading, s.
        ticks_left: Cumulative left count.
        ticks_right: Cumulative right count.
        delta_left: Left counts since the previous reading.
        delta_right: Right counts since the previous reading.
        dt_s: Time since the previous reading, s.
    """

    t: float
    ticks_left: int
    ticks_right: int
    delta_left: int
    delta_right: int
    dt_s: float


@dataclass(frozen=True)
class ImuReading:
    """One IMU sample, as on `MBOT_IMU`.

    Attributes:
        t: Time of the sample, s.
        gyro_z_rad_s: Yaw rate, rad/s, CCW positive (with bias, drift and noise).
        accel_m_s2: (x, y, z) specific force in the body frame, m/s².
        yaw_rad: Heading integrated from the raw gyro since boot, rad, wrapped (drifts).
        temp_c: Temperature, °C.
    """

    t: float
    gyro_z_rad_s: float
    accel_m_s2: tuple[float, float, float]
    yaw_rad: float
    temp_c: float = 25.0


@dataclass(frozen=True)
class WheelTelemetry:
    """Per-wheel controller state at one control tick (WHEEL_TELEMETRY, MBOT_MOTOR_VEL/PWM).

    Attributes:
        t: Time, s.
        setpoint_m_s: (left, right) wheel speed setpoints, m/s, forward positive.
        measured_m_s: (left, right) wheel speeds from the encoders, m/s, forward positive.
        duty: (left, right) motor duty applied, −1 … 1, forward positive.
        integrator: (left, right) PID integral term, duty units.
    """

    t: float
    setpoint_m_s: tuple[float, float]
    measured_m_s: tuple[float, float]
    duty: tuple[float, float]
    integrator: tuple[float, float]


class MotionKind(IntEnum):
    """Kinds of motion command (values as in motion_cmd_t)."""

    STOP = 0
    FORWARD = 1
    TURN = 2


class MotionState(IntEnum):
    """States of a motion command (values as in motion_status_t)."""

    IDLE = 0
    ACTIVE = 1
    DONE = 2
    ABORTED = 3


@dataclass(frozen=True)
class MotionStatus:
    """Progress of the current motion command (MOTION_STATUS).

    Attributes:
        t: Time, s.
        id: The command's id.
        kind: What it does.
        state: Where it is.
        progress: Share done, 0 … 1.
        remaining: Still to go, m (FORWARD) or rad (TURN).
    """

    t: float
    id: int
    kind: MotionKind
    state: MotionState
    progress: float
    remaining: float


@dataclass(frozen=True)
class OdometryStatus:
    """What the odometry is doing (ODOMETRY_STATUS).

    Attributes:
        t: Time, s.
        gyrodometry_enabled: Gyrodometry switched on.
        gyro_used: The last update took the gyro's heading change.
        gyro_switch_count: Updates that took the gyro's heading change.
        gyro_bias_rad_s: Current bias estimate, rad/s (removed from the gyro).
        bias_calibrated: At least one still period has been averaged.
        c_left: Left wheel calibration factor.
        c_right: Right wheel calibration factor.
        track_m: Wheel separation in force, m.
        gyro_threshold_rad: Heading-change disagreement above which the gyro wins, rad.
    """

    t: float
    gyrodometry_enabled: bool
    gyro_used: bool
    gyro_switch_count: int
    gyro_bias_rad_s: float
    bias_calibrated: bool
    c_left: float
    c_right: float
    track_m: float
    gyro_threshold_rad: float
