"""The fake bot on LCM: steps a `FakeBot` in (scaled) real time and speaks the MBot's channels.

Clock: every utime is sim time. The sim clock starts at `SIM_EPOCH_S` (2023-11-14 22:13:20 UTC,
a fixed epoch-like offset, so that runs are repeatable and utimes look like Unix µs) and advances
`speed` sim seconds per wall second (`speed` ≤ 0: as fast as the CPU allows). Like the Pi's
`mbot_lcm_serial`, the fake bot publishes `MBOT_TIMESYNC` at 1 Hz; the ground station never does.

Wheel slots and signs on the wire (MBot Classic): slot 0 left, 1 right, 2 unused (0).
`MBOT_ENCODERS` is raw (driving forward raises the left count and lowers the right one);
`MBOT_MOTOR_VEL`, `MBOT_MOTOR_VEL_CMD` and `MBOT_MOTOR_PWM` use the MBot convention, forward =
left positive, right negative, wheel rad/s (nominal 16 mm radius) or duty. `WHEEL_TELEMETRY` is
BotLab's own: wheel ground speeds in m/s, forward positive on both wheels.

Commands obeyed: MBOT_VEL_CMD, MBOT_MOTOR_VEL_CMD, MBOT_ODOMETRY_RESET, PID_GAINS_SET, MOTION_CMD,
ODOMETRY_CONFIG. A message that does not decode, or carries non-finite numbers, is dropped and
counted per channel (`Bus.stats`), and the bot runs on.
"""

from __future__ import annotations

import logging
import math
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

from bot.motion import MotionCommand
from bot.pid import PidGains, WheelGains
from bot.records import (
    EncoderReading,
    ImuReading,
    MotionKind,
    MotionStatus,
    OdometryStatus,
    WheelTelemetry,
)
from bot.sim.fakebot import FakeBot, SimConfig, SimOutput
from bot.world import load_world
from botlab import channels as ch
from botlab.bus import Bus
from botlab.codec import pose_from_lcm, pose_to_lcm, s_to_us, scan_to_lcm, twist_to_lcm
from botlab.types import Pose2D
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
    pose2D_t,
    sim_status_t,
    timestamp_t,
    twist2D_t,
    wheel_telemetry_t,
)

log = logging.getLogger(__name__)

SIM_EPOCH_S = 1_700_000_000.0
"""Sim time at start, s: utimes look like Unix µs (2023-11-14 22:13:20 UTC), yet repeat."""

SUBSCRIBED_CHANNELS: tuple[str, ...] = (
    ch.MBOT_VEL_CMD,
    ch.MBOT_MOTOR_VEL_CMD,
    ch.MBOT_ODOMETRY_RESET,
    ch.PID_GAINS_SET,
    ch.MOTION_CMD,
    ch.ODOMETRY_CONFIG,
)


@dataclass(frozen=True)
class SimNodeConfig:
    """How the fake bot runs on LCM.

    Attributes:
        world: Shipped world name or path of a ROS map YAML.
        speed: Sim seconds per wall second (≤ 0: as fast as possible).
        seed: Seed of the sim's randomness.
        lcm_url: LCM URL to publish and listen on.
        duration_s: Stop after this much sim time, s (None: run until stopped).
        chunk_s: Sim time advanced between two looks at the bus, s.
        status_period_s: Period of MOTION_STATUS and ODOMETRY_STATUS, s.
        gains_period_s: Period of PID_GAINS (also sent on every change), s.
        timesync_period_s: Period of MBOT_TIMESYNC, s.
        log_period_s: Period of the progress log line (wall time), s.
        sim: The simulated bot (its start_time_s is replaced by SIM_EPOCH_S).
    """

    world: str = "maze"
    speed: float = 1.0
    seed: int = 0
    lcm_url: str = ch.DEFAULT_LCM_URL
    duration_s: float | None = None
    chunk_s: float = 0.02
    status_period_s: float = 0.1
    gains_period_s: float = 1.0
    timesync_period_s: float = 1.0
    log_period_s: float = 10.0
    sim: SimConfig = field(default_factory=SimConfig)


def _finite(*values: float) -> None:
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"non-finite value in command: {values}")


# -- message builders (one per type) ----------------------------------------------------------
def encoders_to_lcm(enc: EncoderReading) -> mbot_encoders_t:
    msg = mbot_encoders_t()
    msg.utime = s_to_us(enc.t)
    msg.ticks = [enc.ticks_left, enc.ticks_right, 0]
    msg.delta_ticks = [enc.delta_left, enc.delta_right, 0]
    msg.delta_time = s_to_us(enc.dt_s)
    return msg


def imu_to_lcm(imu: ImuReading) -> mbot_imu_t:
    msg = mbot_imu_t()
    msg.utime = s_to_us(imu.t)
    msg.gyro = [0.0, 0.0, imu.gyro_z_rad_s]
    msg.accel = list(imu.accel_m_s2)
    msg.mag = [0.0, 0.0, 0.0]
    msg.angles_rpy = [0.0, 0.0, imu.yaw_rad]
    half = 0.5 * imu.yaw_rad
    msg.angles_quat = [math.cos(half), 0.0, 0.0, math.sin(half)]
    msg.temp = imu.temp_c
    return msg


def motor_vel_to_lcm(tel: WheelTelemetry, wheel_radius_m: float) -> mbot_motor_vel_t:
    """Measured wheel speeds, rad/s, MBot signs (forward: left +, right −)."""
    msg = mbot_motor_vel_t()
    msg.utime = s_to_us(tel.t)
    left, right = tel.measured_m_s
    msg.velocity = [left / wheel_radius_m, -right / wheel_radius_m, 0.0]
    return msg


def motor_pwm_to_lcm(tel: WheelTelemetry) -> mbot_motor_pwm_t:
    """Applied duties, MBot raw signs (forward: left +, right −)."""
    msg = mbot_motor_pwm_t()
    msg.utime = s_to_us(tel.t)
    msg.pwm = [tel.duty[0], -tel.duty[1], 0.0]
    return msg


def telemetry_to_lcm(tel: WheelTelemetry) -> wheel_telemetry_t:
    msg = wheel_telemetry_t()
    msg.utime = s_to_us(tel.t)
    msg.setpoint_m_s = list(tel.setpoint_m_s)
    msg.measured_m_s = list(tel.measured_m_s)
    msg.command = list(tel.duty)
    msg.integrator = list(tel.integrator)
    return msg


def gains_to_lcm(gains: PidGains, t_s: float) -> pid_gains_t:
    msg = pid_gains_t()
    msg.utime = s_to_us(t_s)
    wheels = (gains.left, gains.right)
    msg.kp = [w.kp for w in wheels]
    msg.ki = [w.ki for w in wheels]
    msg.kd = [w.kd for w in wheels]
    msg.trim = [w.trim for w in wheels]
    msg.integral_limit = [w.integral_limit for w in wheels]
    return msg


def gains_from_lcm(msg: pid_gains_t, current: PidGains) -> PidGains:
    """Gains from PID_GAINS_SET (per-wheel fields other than the five kept from `current`)."""
    wheels = []
    for i, old in enumerate((current.left, current.right)):
        kp, ki, kd = float(msg.kp[i]), float(msg.ki[i]), float(msg.kd[i])
        trim, limit = float(msg.trim[i]), float(msg.integral_limit[i])
        _finite(kp, ki, kd, trim, limit)
        wheels.append(WheelGains(kp, ki, kd, trim, abs(limit), old.stop_speed_m_s))
    return PidGains(wheels[0], wheels[1])


def motion_status_to_lcm(status: MotionStatus) -> motion_status_t:
    msg = motion_status_t()
    msg.utime = s_to_us(status.t)
    msg.id = status.id
    msg.kind = int(status.kind)
    msg.state = int(status.state)
    msg.progress = status.progress
    msg.remaining = status.remaining
    return msg


def odometry_status_to_lcm(status: OdometryStatus) -> odometry_status_t:
    msg = odometry_status_t()
    msg.utime = s_to_us(status.t)
    msg.gyrodometry_enabled = status.gyrodometry_enabled
    msg.gyro_used = status.gyro_used
    msg.gyro_switch_count = status.gyro_switch_count
    msg.gyro_bias_rad_s = status.gyro_bias_rad_s
    msg.bias_calibrated = status.bias_calibrated
    msg.c_left = status.c_left
    msg.c_right = status.c_right
    msg.track_m = status.track_m
    msg.gyro_threshold_rad = status.gyro_threshold_rad
    return msg


def motion_from_lcm(msg: motion_cmd_t) -> MotionCommand:
    kind = MotionKind(int(msg.kind))  # ValueError (dropped, counted) for an unknown kind
    amount = float(msg.distance_m) if kind == MotionKind.FORWARD else float(msg.angle_rad)
    speed, tolerance = abs(float(msg.speed)), abs(float(msg.tolerance))
    _finite(amount, speed, tolerance)
    return MotionCommand(kind, amount, speed, tolerance, int(msg.id))


class SimNode:
    """A FakeBot on an LCM bus. Call `run()` (blocks) or `step()` repeatedly."""

    def __init__(self, config: SimNodeConfig, bus: Bus | None = None) -> None:
        self.config = config
        self.bus = bus or Bus(config.lcm_url)
        self.world = load_world(config.world)
        sim_cfg = replace(config.sim, start_time_s=SIM_EPOCH_S)
        self.bot = FakeBot(self.world, seed=config.seed, config=sim_cfg)
        self.bot.lidar.warm_up()  # so the first scan does not make the clock stutter
        self._wheel_radius_m = 0.5 * sim_cfg.onboard.odometry.wheel_diameter_m
        self._ticks = 0
        self._next_gains_t = self.bot.t
        self._next_timesync_t = self.bot.t
        self._gains_changed = True
        self.published = 0
        self._subscribe()

    # -- inputs -------------------------------------------------------------------------------
    def _subscribe(self) -> None:
        sub = self.bus.subscribe
        sub(ch.MBOT_VEL_CMD, twist2D_t, self._on_vel_cmd)
        sub(ch.MBOT_MOTOR_VEL_CMD, mbot_motor_vel_t, self._on_motor_vel_cmd)
        sub(ch.MBOT_ODOMETRY_RESET, pose2D_t, self._on_odometry_reset)
        sub(ch.PID_GAINS_SET, pid_gains_t, self._on_gains)
        sub(ch.MOTION_CMD, motion_cmd_t, self._on_motion)
        sub(ch.ODOMETRY_CONFIG, odometry_config_t, self._on_odometry_config)

    def _on_vel_cmd(self, msg: twist2D_t) -> None:
        _finite(msg.vx, msg.wz)
        self.bot.command_velocity(float(msg.vx), float(msg.wz))

    def _on_motor_vel_cmd(self, msg: mbot_motor_vel_t) -> None:
        left_rad_s, right_rad_s = float(msg.velocity[0]), float(msg.velocity[1])
        _finite(left_rad_s, right_rad_s)
        r = self._wheel_radius_m
        self.bot.command_wheel_speeds(left_rad_s * r, -right_rad_s * r)

    def _on_odometry_reset(self, msg: pose2D_t) -> None:
        pose = pose_from_lcm(msg)
        _finite(pose.x, pose.y, pose.theta)
        self.bot.reset_odometry(Pose2D(pose.x, pose.y, pose.theta, self.bot.t))

    def _on_gains(self, msg: pid_gains_t) -> None:
        self.bot.set_gains(gains_from_lcm(msg, self.bot.gains))
        self._gains_changed = True

    def _on_motion(self, msg: motion_cmd_t) -> None:
        cmd = motion_from_lcm(msg)
        self.bot.command_motion(
            cmd.kind, cmd.amount, cmd.speed, tolerance=cmd.tolerance, command_id=cmd.id
        )

    def _on_odometry_config(self, msg: odometry_config_t) -> None:
        values = (msg.c_left, msg.c_right, msg.track_m, msg.gyro_threshold_rad)
        _finite(*values)
        if any(v < 0 for v in values):
            raise ValueError(f"negative odometry setting: {values}")
        changes: dict[str, float | bool] = {"gyrodometry": bool(msg.gyrodometry_enabled)}
        for name, value in zip(
            ("c_left", "c_right", "track_m", "gyro_threshold_rad"), values, strict=True
        ):
            if value > 0:
                changes[name] = float(value)
        self.bot.configure_odometry(**changes)

    # -- outputs ------------------------------------------------------------------------------
    def _publish(self, channel: str, msg: object) -> None:
        self.bus.publish(channel, msg)  # type: ignore[arg-type]
        self.published += 1

    def publish_output(self, out: SimOutput) -> None:
        """Publish what one `advance` produced (status channels every status_period_s)."""
        status_every = max(1, round(self.config.status_period_s * self._control_rate_hz()))
        for i, enc in enumerate(out.encoders):
            tel = out.telemetry[i]
            self._publish(ch.MBOT_ENCODERS, encoders_to_lcm(enc))
            self._publish(ch.MBOT_IMU, imu_to_lcm(out.imu[i]))
            self._publish(ch.MBOT_ODOMETRY, pose_to_lcm(out.odometry[i]))
            self._publish(ch.MBOT_VEL, twist_to_lcm(out.velocity[i]))
            self._publish(ch.MBOT_MOTOR_VEL, motor_vel_to_lcm(tel, self._wheel_radius_m))
            self._publish(ch.MBOT_MOTOR_PWM, motor_pwm_to_lcm(tel))
            self._publish(ch.WHEEL_TELEMETRY, telemetry_to_lcm(tel))
            self._publish(ch.TRUE_POSE, pose_to_lcm(out.truth[i]))
            if self._ticks % status_every == 0:
                self._publish(ch.MOTION_STATUS, motion_status_to_lcm(self.bot.motion_status))
                self._publish(ch.ODOMETRY_STATUS, odometry_status_to_lcm(self.bot.odometry_status))
            self._ticks += 1
        for scan in out.scans:
            self._publish(ch.LIDAR, scan_to_lcm(scan))

    def publish_periodic(self) -> None:
        """PID_GAINS (on change and every gains_period_s) and MBOT_TIMESYNC, when due."""
        t = self.bot.t
        if self._gains_changed or t >= self._next_gains_t - 1e-6:
            self._publish(ch.PID_GAINS, gains_to_lcm(self.bot.gains, t))
            self._gains_changed = False
            self._next_gains_t = t + self.config.gains_period_s
        if t >= self._next_timesync_t - 1e-6:
            stamp = timestamp_t()
            stamp.utime = s_to_us(t)
            self._publish(ch.MBOT_TIMESYNC, stamp)
            self._publish(ch.SIM_STATUS, self._sim_status(t))
            self._next_timesync_t += self.config.timesync_period_s

    def _sim_status(self, t: float) -> sim_status_t:
        msg = sim_status_t()
        msg.utime = s_to_us(t)
        msg.world = self.config.world
        msg.start = pose_to_lcm(self.world.start)
        msg.collisions = self.bot.collisions
        msg.speed_factor = self.config.speed
        return msg

    def _control_rate_hz(self) -> float:
        return self.bot.config.onboard.control_rate_hz

    def step(self) -> SimOutput:
        """Handle waiting commands, advance one chunk, publish."""
        self.bus.handle_pending()
        self.publish_periodic()
        out = self.bot.advance(self.config.chunk_s)
        self.publish_output(out)
        return out

    def dropped_counts(self) -> dict[str, int]:
        """Dropped messages per subscribed channel."""
        return {c: s.dropped for c, s in self.bus.stats.items()}

    def run(self, stop: threading.Event | None = None) -> None:
        """Run until `stop` is set or `duration_s` of sim time has passed."""
        cfg = self.config
        stop = stop or threading.Event()
        t0_sim, t0_wall = self.bot.t, time.monotonic()
        next_log = t0_wall + cfg.log_period_s
        log.info(
            "fake bot in %s (seed %d) at %s× real time on %s",
            self.world.name,
            cfg.seed,
            cfg.speed if cfg.speed > 0 else "max",
            cfg.lcm_url,
        )
        while not stop.is_set():
            if cfg.duration_s is not None and self.bot.t - t0_sim >= cfg.duration_s - 1e-9:
                break
            self.step()
            now = time.monotonic()
            if cfg.speed > 0:
                wall_due = t0_wall + (self.bot.t - t0_sim) / cfg.speed
                # Listen for commands while waiting for wall time to catch up with sim time.
                while now < wall_due and not stop.is_set():
                    self.bus.handle(wall_due - now)
                    now = time.monotonic()
            if now >= next_log:
                next_log = now + cfg.log_period_s
                self._log_progress(now - t0_wall, t0_sim)
        self._log_progress(time.monotonic() - t0_wall, t0_sim)

    def _log_progress(self, wall_s: float, t0_sim: float) -> None:
        sim_s = self.bot.t - t0_sim
        log.info(
            "sim %.1f s in %.1f s wall (%.1f×), %d published, %d collisions, dropped %s",
            sim_s,
            wall_s,
            sim_s / wall_s if wall_s > 0 else 0.0,
            self.published,
            self.bot.collisions,
            self.dropped_counts(),
        )


def start_sim_thread(config: SimNodeConfig) -> tuple[SimNode, threading.Thread, threading.Event]:
    """Run the fake bot in this process on a daemon thread; set the event to stop it."""
    node = SimNode(config)
    stop = threading.Event()
    thread = threading.Thread(target=node.run, args=(stop,), name="fake-bot", daemon=True)
    thread.start()
    return node, thread, stop


def sim_command(
    *,
    world: str = "maze",
    speed: float = 1.0,
    seed: int = 0,
    lcm_url: str = ch.DEFAULT_LCM_URL,
    extra_args: Sequence[str] = (),
) -> list[str]:
    """The argv of `botlab sim` with these settings (this interpreter)."""
    return [
        sys.executable,
        "-m",
        "botlab.cli",
        "sim",
        "--world",
        world,
        "--speed",
        str(speed),
        "--seed",
        str(seed),
        "--lcm-url",
        lcm_url,
        *extra_args,
    ]


def start_sim_process(
    *,
    world: str = "maze",
    speed: float = 1.0,
    seed: int = 0,
    lcm_url: str = ch.DEFAULT_LCM_URL,
    extra_args: Sequence[str] = (),
    **popen_kwargs: object,
) -> subprocess.Popen[bytes]:
    """Start `botlab sim` as a child process (terminate() it to stop)."""
    argv = sim_command(world=world, speed=speed, seed=seed, lcm_url=lcm_url, extra_args=extra_args)
    return subprocess.Popen(argv, **popen_kwargs)  # type: ignore[call-overload, no-any-return]
