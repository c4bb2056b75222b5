"""The fake bot on LCM: steps a `FakeBot` in (scaled) real time and speaks the MBot's channels.

Clock: every utime is sim time. The sim clock starts at `SIM_EPOCH_S` (2023-11-14 22:13:20 UTC,
a fixed epoch-like offset, so that runs are repeatable and utimes look like Unix µs) and advances
`speed` sim seconds per wall second (`speed` ≤ 0: as fast as the CPU allows). Like the Pi's
`mbot_lcm_serial`, the fake bot publishes `MBOT_TIMESYNC` at 1 Hz; the ground station never does.

Wheel slots and signs on the wire (MBot Classic): slot 0 left, 1 right, 2 unused (0).
`MBOT_ENCODERS` is raw (driving forward raises the left count and lowers the right one);
`MBOT_MOTOR_VEL`, `MBOT_MOTOR_VEL_CMD` and `MBOT_MOTOR_PWM` use the MBot convention, forward =
left positive, right negative, wheel rad/s (nominal 16 mm radius) or duty. `WHEEL_TELEMETRY` is
BotLab's own: wheel ground speeds in m/s, forward positive on both wheels. `MBOT_ANALOG_IN`
(10 Hz, not every tick as on the MBot) carries the simulated battery in `volts[3]`
(`bot.sim.battery`; `--battery-v` sets its start voltage).

Commands obeyed: MBOT_VEL_CMD, MBOT_MOTOR_VEL_CMD, MBOT_ODOMETRY_RESET, PID_GAINS_SET, MOTION_CMD,
ODOMETRY_CONFIG. A message that does not decode, or carries non-finite numbers, is dropped and
counted per channel (`Bus.stats`), and the bot runs on.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from bot.sim import saved_pose
from bot.sim.fakebot import FakeBot, SimConfig, SimOutput
from bot.world import load_world
from botlab import channels as ch
from botlab import codec
from botlab.bus import Bus
from botlab.messages import (
    BotTime,
    MotionCommand,
    MotorPwm,
    MotorVelocities,
    OdometryCalibration,
    PidGains,
    SimStatus,
    WheelGains,
    WheelTelemetry,
)
from botlab.nodes import spin
from botlab.types import Pose2D, Twist2D

log = logging.getLogger(__name__)

SIM_EPOCH_S = 1_700_000_000.0
"""Sim time at start, s: utimes look like Unix µs (2023-11-14 22:13:20 UTC), yet repeat."""

MAX_WAIT_S = 0.1
"""Longest wait for commands in one `spin_once`, wall s (a stop request is seen this soon)."""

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
        publish_clock: Publish SIM_CLOCK after every step: the clock of the nodes run with
            `--sim-time` (ROS's `/clock`).
        sim: The simulated bot (its start_time_s is replaced by SIM_EPOCH_S).
        pose_file: Where the bot's true pose, odometry and clock are kept (`bot.sim.saved_pose`,
            written every SAVE_PERIOD_S of sim time and on close): when it holds a state of this
            world at start, the bot starts there (a resumed demo finds it where it was) instead
            of at the world's start and SIM_EPOCH_S. None: not kept.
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
    publish_clock: bool = False
    sim: SimConfig = field(default_factory=SimConfig)
    pose_file: str | None = None


COMMAND_LIMIT = 1e6
"""No command value (m, m/s, rad, rad/s, duty, gain) of any robot is this large: beyond it a
value is refused, before it reaches the physics and comes back as an unpackable float32."""


def _finite(*values: float) -> None:
    if not all(math.isfinite(v) and abs(v) <= COMMAND_LIMIT for v in values):
        raise ValueError(f"non-finite or absurd value in command: {values}")


def motor_velocities(tel: WheelTelemetry, wheel_radius_m: float) -> MotorVelocities:
    """Measured wheel speeds, rad/s, MBot signs (forward: left +, right −)."""
    left, right = tel.measured_m_s
    return MotorVelocities(tel.t, left / wheel_radius_m, -right / wheel_radius_m)


def motor_pwm(tel: WheelTelemetry) -> MotorPwm:
    """Applied duties, MBot raw signs (forward: left +, right −)."""
    return MotorPwm(tel.t, tel.duty[0], -tel.duty[1])


def checked_gains(gains: PidGains) -> PidGains:
    """Gains from PID_GAINS_SET as the firmware takes them (finite; |integral_limit|)."""
    wheels = []
    for w in (gains.left, gains.right):
        _finite(w.kp, w.ki, w.kd, w.trim, w.integral_limit)
        wheels.append(WheelGains(w.kp, w.ki, w.kd, w.trim, abs(w.integral_limit)))
    return PidGains(wheels[0], wheels[1], gains.t)


def checked_motion(cmd: MotionCommand) -> MotionCommand:
    """A MOTION_CMD as the firmware takes it: finite, speed and tolerance as magnitudes."""
    _finite(cmd.distance_m, cmd.angle_rad, cmd.speed, cmd.tolerance)
    return MotionCommand.of(
        cmd.kind, cmd.amount, speed=abs(cmd.speed), tolerance=abs(cmd.tolerance), id=cmd.id
    )


class SimNode:
    """A FakeBot on an LCM bus. Call `run()` (blocks) or `step()` repeatedly."""

    def __init__(self, config: SimNodeConfig, bus: Bus | None = None) -> None:
        self.config = config
        self.bus = bus or Bus(config.lcm_url)
        self.world = load_world(config.world)
        self._pose_file = None if config.pose_file is None else Path(config.pose_file)
        saved = self._saved_pose()
        start_s = SIM_EPOCH_S if saved is None else saved.t_s
        sim_cfg = replace(config.sim, start_time_s=start_s)
        start = None if saved is None else saved.truth
        self.bot = FakeBot(self.world, seed=config.seed, config=sim_cfg, start=start)
        if saved is not None:
            self.bot.reset_odometry(saved.odometry)
        self.resumed = saved
        """The saved state the bot started from (None: the world's start)."""
        self._next_save_t = self.bot.t
        self.bot.lidar.warm_up()  # so the first scan does not make the clock stutter
        self._wheel_radius_m = 0.5 * sim_cfg.onboard.odometry.wheel_diameter_m
        self._ticks = 0
        self._next_gains_t = self.bot.t
        self._next_timesync_t = self.bot.t
        self._gains_changed = True
        self.published = 0
        self._started: tuple[float, float] | None = None
        """(sim, wall) time of the first `spin_once`, s."""
        self._subscribe()

    def _saved_pose(self) -> saved_pose.SavedPose | None:
        if self._pose_file is None:
            return None
        try:
            saved = saved_pose.read(self._pose_file, self.world)
        except FileNotFoundError:
            return None
        except (OSError, saved_pose.SavedPoseError) as exc:
            log.warning("not resuming the saved pose: %s; starting at the world's start", exc)
            return None
        log.info(
            "resuming the saved pose: true (%.3f, %.3f, %.3f), odometry (%.3f, %.3f, %.3f)",
            *(saved.truth.x, saved.truth.y, saved.truth.theta),
            *(saved.odometry.x, saved.odometry.y, saved.odometry.theta),
        )
        return saved

    def save_pose(self) -> None:
        """Write the true pose, odometry and clock to `pose_file` (a failure is logged)."""
        if self._pose_file is None:
            return
        state = saved_pose.SavedPose(
            self.world.name, self.bot.t, self.bot.true_pose, self.bot.odometry_pose
        )
        try:
            saved_pose.write(self._pose_file, state)
        except (OSError, ValueError) as exc:  # a full disk must not stop the bot
            log.warning("saving the sim pose to %s failed: %s", self._pose_file, exc)

    # -- inputs -------------------------------------------------------------------------------
    def _subscribe(self) -> None:
        sub = self.bus.subscribe
        sub(ch.MBOT_VEL_CMD, codec.TWIST, self._on_vel_cmd)
        sub(ch.MBOT_MOTOR_VEL_CMD, codec.MOTOR_VELOCITIES, self._on_motor_vel_cmd)
        sub(ch.MBOT_ODOMETRY_RESET, codec.POSE, self._on_odometry_reset)
        sub(ch.PID_GAINS_SET, codec.PID_GAINS, self._on_gains)
        sub(ch.MOTION_CMD, codec.MOTION_CMD, self._on_motion)
        sub(ch.ODOMETRY_CONFIG, codec.ODOMETRY_CALIBRATION, self._on_odometry_config)

    def _on_vel_cmd(self, twist: Twist2D) -> None:
        _finite(twist.vx, twist.wz)
        self.bot.command_velocity(twist.vx, twist.wz)

    def _on_motor_vel_cmd(self, cmd: MotorVelocities) -> None:
        _finite(cmd.left_rad_s, cmd.right_rad_s)
        r = self._wheel_radius_m
        self.bot.command_wheel_speeds(cmd.left_rad_s * r, -cmd.right_rad_s * r)

    def _on_odometry_reset(self, pose: Pose2D) -> None:
        _finite(pose.x, pose.y, pose.theta)
        self.bot.reset_odometry(Pose2D(pose.x, pose.y, pose.theta, self.bot.t))

    def _on_gains(self, gains: PidGains) -> None:
        self.bot.set_gains(checked_gains(gains))
        self._gains_changed = True

    def _on_motion(self, cmd: MotionCommand) -> None:
        cmd = checked_motion(cmd)
        self.bot.command_motion(
            cmd.kind, cmd.amount, cmd.speed, tolerance=cmd.tolerance, command_id=cmd.id
        )

    def _on_odometry_config(self, cal: OdometryCalibration) -> None:
        values = (cal.c_left, cal.c_right, cal.track_m, cal.gyro_threshold_rad)
        _finite(*values)
        if any(v < 0 for v in values):
            raise ValueError(f"negative odometry setting: {values}")
        changes: dict[str, float | bool] = {"gyrodometry": cal.gyrodometry_enabled}
        for name, value in zip(
            ("c_left", "c_right", "track_m", "gyro_threshold_rad"), values, strict=True
        ):
            if value > 0:
                changes[name] = float(value)
        self.bot.configure_odometry(**changes)

    # -- outputs ------------------------------------------------------------------------------
    def _publish(self, channel: str, value: object) -> None:
        self.bus.publish_bytes(channel, codec.channel_codec(channel).encode(value))
        self.published += 1

    def publish_output(self, out: SimOutput) -> None:
        """Publish what one `advance` produced (status channels every status_period_s)."""
        status_every = max(1, round(self.config.status_period_s * self._control_rate_hz()))
        for i, enc in enumerate(out.encoders):
            tel = out.telemetry[i]
            self._publish(ch.MBOT_ENCODERS, enc)
            self._publish(ch.MBOT_IMU, out.imu[i])
            self._publish(ch.MBOT_ODOMETRY, out.odometry[i])
            self._publish(ch.MBOT_VEL, out.velocity[i])
            self._publish(ch.MBOT_MOTOR_VEL, motor_velocities(tel, self._wheel_radius_m))
            self._publish(ch.MBOT_MOTOR_PWM, motor_pwm(tel))
            self._publish(ch.WHEEL_TELEMETRY, tel)
            self._publish(ch.TRUE_POSE, out.truth[i])
            if self._ticks % status_every == 0:
                self._publish(ch.MOTION_STATUS, self.bot.motion_status)
                self._publish(ch.ODOMETRY_STATUS, self.bot.odometry_status)
            self._ticks += 1
        for reading in out.analog:
            self._publish(ch.MBOT_ANALOG_IN, reading)
        for scan in out.scans:
            self._publish(ch.LIDAR, scan)

    def publish_periodic(self) -> None:
        """PID_GAINS (on change and every gains_period_s) and MBOT_TIMESYNC, when due."""
        t = self.bot.t
        if self._gains_changed or t >= self._next_gains_t - 1e-6:
            gains = self.bot.gains
            self._publish(ch.PID_GAINS, PidGains(gains.left, gains.right, t))
            self._gains_changed = False
            self._next_gains_t = t + self.config.gains_period_s
        if t >= self._next_timesync_t - 1e-6:
            self._publish(ch.MBOT_TIMESYNC, BotTime(t))
            self._publish(ch.SIM_STATUS, self._sim_status(t))
            self._next_timesync_t += self.config.timesync_period_s

    def _sim_status(self, t: float) -> SimStatus:
        return SimStatus(
            t, self.config.world, self.world.start, self.bot.collisions, self.config.speed
        )

    def _control_rate_hz(self) -> float:
        return self.bot.config.onboard.control_rate_hz

    def step(self) -> SimOutput:
        """Handle waiting commands, advance one chunk, publish."""
        self.bus.handle_pending()
        self.publish_periodic()
        out = self.bot.advance(self.config.chunk_s)
        self.publish_output(out)
        if self.config.publish_clock:  # last: a node that sees it has the step's messages
            self._publish(ch.SIM_CLOCK, BotTime(self.bot.t))
        if self._pose_file is not None and self.bot.t >= self._next_save_t - 1e-9:
            self.save_pose()
            self._next_save_t = self.bot.t + saved_pose.SAVE_PERIOD_S
        return out

    def dropped_counts(self) -> dict[str, int]:
        """Dropped messages per subscribed channel."""
        return {c: s.dropped for c, s in self.bus.stats.items()}

    def spin_once(self) -> bool:
        """Step one chunk when wall time has caught up with sim time; else listen for commands.

        Returns:
            False once `duration_s` of sim time has passed, else True.
        """
        cfg = self.config
        if self._started is None:
            self._started = (self.bot.t, time.monotonic())
            log.info(
                "fake bot in %s (seed %d) at %s× real time on %s",
                self.world.name,
                cfg.seed,
                cfg.speed if cfg.speed > 0 else "max",
                cfg.lcm_url,
            )
        t0_sim, t0_wall = self._started
        if cfg.duration_s is not None and self.bot.t - t0_sim >= cfg.duration_s - 1e-9:
            return False
        if cfg.speed > 0:
            wait_s = t0_wall + (self.bot.t - t0_sim) / cfg.speed - time.monotonic()
            if wait_s > 0:
                self.bus.handle(min(wait_s, MAX_WAIT_S))
                return True
        self.step()
        return True

    def run(self, stop: threading.Event | None = None) -> None:
        """Run until `stop` is set or `duration_s` of sim time has passed."""
        spin(self, stop or threading.Event(), report_period_s=self.config.log_period_s)
        log.info("%s", self.report())

    def report(self) -> str:
        """Sim and wall time so far, messages published, collisions, drops per channel."""
        t0_sim, t0_wall = self._started or (self.bot.t, time.monotonic())
        sim_s, wall_s = self.bot.t - t0_sim, time.monotonic() - t0_wall
        factor = sim_s / wall_s if wall_s > 0 else 0.0
        return (
            f"sim {sim_s:.1f} s in {wall_s:.1f} s wall ({factor:.1f}×), "
            f"{self.published} published, {self.bot.collisions} collisions, "
            f"dropped {self.dropped_counts()}"
        )

    def close(self) -> None:
        """Save the pose one last time (nothing to send: the motors stop with the process)."""
        self.save_pose()


def start_sim_thread(config: SimNodeConfig) -> tuple[SimNode, threading.Thread, threading.Event]:
    """Run the fake bot in this process on a daemon thread; set the event to stop it."""
    node = SimNode(config)
    stop = threading.Event()
    thread = threading.Thread(target=node.run, args=(stop,), name="fake-bot", daemon=True)
    thread.start()
    return node, thread, stop
