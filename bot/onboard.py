"""The bot's on-board control loop: odometry, drive modes, motion commands, PID, watchdog.

What a real MaeBot runs at its control rate. Each `tick` takes the encoder reading and gyro sample
of that instant and returns the two motor duties plus everything the bot reports. Drive mode is
latched by the last command, as on the MBot: a body velocity (MBOT_VEL_CMD), wheel speeds
(MBOT_MOTOR_VEL_CMD, closed-loop here through the same PID) or a motion command (MOTION_CMD).

Watchdog: in velocity and wheel-speed mode, when no command has arrived for `watchdog_timeout_s`
the setpoints drop to zero and the motors stop (a later command resumes). A motion command is
exempt while it runs (it is a command to completion) and stops the bot itself when done.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

from bot.motion import MotionConfig, MotionController, body_to_wheels
from bot.odometry import Odometry, OdometryConfig
from bot.pid import WheelPid
from botlab.codes import MotionKind
from botlab.messages import EncoderReading, MotionCommand, PidGains, WheelTelemetry
from botlab.types import Pose2D, Twist2D


class DriveMode(Enum):
    """What the last command asked for."""

    IDLE = "idle"
    VELOCITY = "velocity"
    WHEELS = "wheels"
    MOTION = "motion"


@dataclass(frozen=True)
class OnboardConfig:
    """Settings of the on-board loop.

    Attributes:
        control_rate_hz: Rate of `tick`, Hz (≥ 50).
        watchdog_timeout_s: Motors stop this long after the last command, s (≤ 0: never).
        speed_filter: Weight of the newest encoder speed in the measured-speed low-pass (0 … 1].
        gains: Default PID gains.
        odometry: Odometry settings (nominal geometry, calibration, gyrodometry).
        motion: Motion-command settings.
    """

    control_rate_hz: float = 50.0
    watchdog_timeout_s: float = 0.5
    speed_filter: float = 0.6
    gains: PidGains = field(default_factory=PidGains)
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)


@dataclass(frozen=True)
class TickOutput:
    """What one control tick produced.

    Attributes:
        duty_left: Left motor duty, −1 … 1, forward positive.
        duty_right: Right motor duty, −1 … 1, forward positive.
        odometry: Odometry pose after this tick.
        velocity: Measured body velocity (from the encoders).
        telemetry: Per-wheel loop state.
    """

    duty_left: float
    duty_right: float
    odometry: Pose2D
    velocity: Twist2D
    telemetry: WheelTelemetry


class OnboardController:
    """The firmware of the fake bot, independent of the simulator (time is passed in)."""

    def __init__(self, config: OnboardConfig | None = None, t_s: float = 0.0) -> None:
        self.config = config or OnboardConfig()
        self.odometry = Odometry(self.config.odometry)
        self.motion = MotionController(self.config.motion)
        self.pids = (WheelPid(self.config.gains.left), WheelPid(self.config.gains.right))
        self.mode = DriveMode.IDLE
        self.watchdog_tripped = False
        self.watchdog_trips = 0
        self._last_cmd_t = t_s
        self._body_cmd = (0.0, 0.0)
        self._wheel_cmd = (0.0, 0.0)
        self._measured = [0.0, 0.0]
        self.velocity = Twist2D(0.0, 0.0, t_s)

    @property
    def gains(self) -> PidGains:
        return PidGains(self.pids[0].gains, self.pids[1].gains)

    def set_gains(self, gains: PidGains) -> None:
        """New PID gains, in force from the next tick (integral state kept)."""
        self.pids[0].gains, self.pids[1].gains = gains.left, gains.right

    def command_velocity(self, vx_m_s: float, wz_rad_s: float, t_s: float) -> None:
        """Body-velocity mode (MBOT_VEL_CMD): vx m/s forward, wz rad/s CCW."""
        self._leave_motion()
        self.mode = DriveMode.VELOCITY
        self._body_cmd = (vx_m_s, wz_rad_s)
        self._feed_watchdog(t_s)

    def command_wheel_speeds(self, left_m_s: float, right_m_s: float, t_s: float) -> None:
        """Wheel-speed mode (MBOT_MOTOR_VEL_CMD): ground speeds, m/s, forward positive."""
        self._leave_motion()
        self.mode = DriveMode.WHEELS
        self._wheel_cmd = (left_m_s, right_m_s)
        self._feed_watchdog(t_s)

    def command_motion(self, cmd: MotionCommand, t_s: float) -> None:
        """Start a motion command (STOP stops the bot and ends any motion)."""
        self._feed_watchdog(t_s)
        self.motion.start(cmd, self.odometry.pose, t_s)
        self.mode = DriveMode.MOTION if cmd.kind != MotionKind.STOP else DriveMode.IDLE

    def stop(self, t_s: float) -> None:
        """Stop now (as a STOP motion command)."""
        self.command_motion(MotionCommand(MotionKind.STOP), t_s)

    def reset_odometry(self, pose: Pose2D) -> None:
        """MBOT_ODOMETRY_RESET: put the odometry at `pose`."""
        self.odometry.reset(pose)

    def _leave_motion(self) -> None:
        if self.mode == DriveMode.MOTION:
            self.motion.abort()

    def _feed_watchdog(self, t_s: float) -> None:
        self._last_cmd_t = t_s
        self.watchdog_tripped = False

    def _setpoints(self, t_s: float) -> tuple[float, float]:
        cfg = self.config
        track = self.odometry.config.track_m
        if self.mode == DriveMode.MOTION:
            vx, wz = self.motion.update(self.odometry.pose, self.velocity.vx, self.velocity.wz, t_s)
            if not self.motion.active:
                self.mode = DriveMode.IDLE
            return body_to_wheels(vx, wz, track)
        if self.mode in (DriveMode.VELOCITY, DriveMode.WHEELS):
            timeout = cfg.watchdog_timeout_s
            if timeout > 0 and t_s - self._last_cmd_t > timeout + 1e-9:
                if not self.watchdog_tripped:
                    self.watchdog_trips += 1
                self.watchdog_tripped = True
                self.mode = DriveMode.IDLE
                return 0.0, 0.0
            if self.mode == DriveMode.VELOCITY:
                return body_to_wheels(*self._body_cmd, track)
            return self._wheel_cmd
        return 0.0, 0.0

    def tick(self, enc: EncoderReading, gyro_z_rad_s: float) -> TickOutput:
        """One control period at time enc.t: odometry, setpoints, PID, duties."""
        t = enc.t
        step = self.odometry.update(enc, gyro_z_rad_s)
        if enc.dt_s > 0:
            alpha = self.config.speed_filter
            raw = (step.d_left_m / enc.dt_s, step.d_right_m / enc.dt_s)
            for i in range(2):
                self._measured[i] += alpha * (raw[i] - self._measured[i])
        track = self.odometry.config.track_m
        vx = 0.5 * (self._measured[0] + self._measured[1])
        wz = (self._measured[1] - self._measured[0]) / track
        if enc.dt_s > 0 and step.gyro_used:
            wz = step.dtheta_gyro_rad / enc.dt_s
        self.velocity = Twist2D(vx, wz, t)
        setpoints = self._setpoints(t)
        dt = enc.dt_s if enc.dt_s > 0 else 1.0 / self.config.control_rate_hz
        duties = tuple(
            pid.update(sp, meas, dt)
            for pid, sp, meas in zip(self.pids, setpoints, self._measured, strict=True)
        )
        telemetry = WheelTelemetry(
            t,
            (setpoints[0], setpoints[1]),
            (self._measured[0], self._measured[1]),
            (duties[0], duties[1]),
            (self.pids[0].integral_duty, self.pids[1].integral_duty),
        )
        return TickOutput(duties[0], duties[1], step.pose, self.velocity, telemetry)
