"""`FakeBot`: the simulated MaeBot, stepped in process (physics + sensors + on-board control).

Clock: physics runs at `physics_rate_hz` (200 Hz by default); the on-board loop, encoders and IMU
at `onboard.control_rate_hz` (50 Hz); the LIDAR at its own rate (8 Hz). Sim time is
`start_time_s + steps / physics_rate_hz` (counted in whole steps, so it never drifts).
Randomness comes from one `numpy.random.Generator` tree seeded by `seed`: same seed, same run.

    bot = FakeBot(load_world("maze"), seed=1)
    bot.command_velocity(0.2, 0.0)
    out = bot.advance(1.0)          # out.scans, out.odometry, out.truth, out.encoders, ...
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bot.onboard import OnboardConfig, OnboardController
from bot.sim.battery import BatteryConfig, BatteryModel
from bot.sim.encoders import EncoderConfig, EncoderModel
from bot.sim.imu import ImuConfig, ImuModel
from bot.sim.lidar import LidarConfig, LidarModel
from bot.sim.physics import DiffDrivePlant, PlantConfig
from bot.world import World
from botlab.codes import MotionKind
from botlab.messages import (
    AnalogReading,
    EncoderReading,
    ImuReading,
    MotionCommand,
    MotionStatus,
    OdometryStatus,
    PidGains,
    WheelTelemetry,
)
from botlab.types import LidarScan, Pose2D, Twist2D


@dataclass(frozen=True)
class SimConfig:
    """Everything about the simulated bot.

    Attributes:
        physics_rate_hz: Physics steps per second (≥ 200; a multiple of the control rate).
        start_time_s: Sim time at the start, s (the LCM node uses an epoch-like offset).
        lidar_enabled: Cast LIDAR scans (off: faster, no scans).
        plant: True robot (wheels, motors, traction, footprint).
        encoders: Encoder counts and signs.
        imu: Gyro errors.
        lidar: RPLIDAR A1 model.
        onboard: The bot's own control loop (rates, PID, odometry, motion, watchdog).
        battery: The battery behind MBOT_ANALOG_IN (start voltage, drain, noise, rate).
    """

    physics_rate_hz: float = 200.0
    start_time_s: float = 0.0
    lidar_enabled: bool = True
    plant: PlantConfig = field(default_factory=PlantConfig)
    encoders: EncoderConfig = field(default_factory=EncoderConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    onboard: OnboardConfig = field(default_factory=OnboardConfig)
    battery: BatteryConfig = field(default_factory=BatteryConfig)


@dataclass
class SimOutput:
    """What the bot produced during one `advance`, in time order.

    The control-rate lists (`encoders`, `imu`, `odometry`, `truth`, `velocity`, `telemetry`)
    have one entry per control tick and share their index (same instant).

    Attributes:
        scans: LIDAR revolutions that ended.
        encoders: Raw encoder readings (MBOT_ENCODERS).
        imu: IMU samples (MBOT_IMU).
        odometry: On-board odometry poses (MBOT_ODOMETRY).
        truth: True poses at the same instants (TRUE_POSE).
        velocity: Measured body velocities (MBOT_VEL).
        telemetry: Per-wheel loop states (WHEEL_TELEMETRY, MBOT_MOTOR_VEL, MBOT_MOTOR_PWM).
        analog: Analog readings with the battery voltage (MBOT_ANALOG_IN), at the battery's
            `analog_rate_hz` (on control ticks).
    """

    scans: list[LidarScan] = field(default_factory=list)
    encoders: list[EncoderReading] = field(default_factory=list)
    imu: list[ImuReading] = field(default_factory=list)
    odometry: list[Pose2D] = field(default_factory=list)
    truth: list[Pose2D] = field(default_factory=list)
    velocity: list[Twist2D] = field(default_factory=list)
    telemetry: list[WheelTelemetry] = field(default_factory=list)
    analog: list[AnalogReading] = field(default_factory=list)

    def extend(self, other: SimOutput) -> None:
        """Append another output's records to this one's."""
        self.scans += other.scans
        self.encoders += other.encoders
        self.imu += other.imu
        self.odometry += other.odometry
        self.truth += other.truth
        self.velocity += other.velocity
        self.telemetry += other.telemetry
        self.analog += other.analog


class FakeBot:
    """A simulated MaeBot in a world; drive it with `command_*`, step it with `advance`."""

    def __init__(
        self,
        world: World,
        *,
        seed: int = 0,
        config: SimConfig | None = None,
        start: Pose2D | None = None,
    ) -> None:
        self.world = world
        self.config = cfg = config or SimConfig()
        self.seed = seed
        control_hz = cfg.onboard.control_rate_hz
        ratio = cfg.physics_rate_hz / control_hz
        if cfg.physics_rate_hz < 200 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"physics_rate_hz {cfg.physics_rate_hz} must be ≥ 200 and a multiple of "
                f"control_rate_hz {control_hz}"
            )
        self._steps_per_tick = round(ratio)
        self._dt = 1.0 / cfg.physics_rate_hz
        self._step = 0
        self._target_steps = 0.0
        imu_seed, lidar_seed, battery_seed = np.random.SeedSequence(seed).spawn(3)
        start_pose = start or world.start
        t0 = cfg.start_time_s
        self.plant = DiffDrivePlant(
            world, cfg.plant, Pose2D(start_pose.x, start_pose.y, start_pose.theta, t0)
        )
        self.encoders = EncoderModel(cfg.encoders)
        self.imu = ImuModel(cfg.imu, np.random.default_rng(imu_seed))
        self.lidar = LidarModel(world, cfg.lidar, np.random.default_rng(lidar_seed), t0)
        self.lidar.enabled = cfg.lidar_enabled
        self.onboard = OnboardController(cfg.onboard, t0)
        self.battery = BatteryModel(cfg.battery, np.random.default_rng(battery_seed))
        self._analog_every = max(1, round(control_hz / cfg.battery.analog_rate_hz))
        self._duty = (0.0, 0.0)
        self._last_imu: ImuReading | None = None

    # -- clock and state -------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Sim time, s."""
        return self.config.start_time_s + self._step * self._dt

    @property
    def true_pose(self) -> Pose2D:
        """Ground truth (world frame)."""
        return self.plant.pose

    @property
    def odometry_pose(self) -> Pose2D:
        """The on-board odometry estimate (odometry frame)."""
        return self.onboard.odometry.pose

    @property
    def collisions(self) -> int:
        """Wall contacts so far."""
        return self.plant.collisions

    @property
    def motion_status(self) -> MotionStatus:
        return self.onboard.motion.status(self.t)

    @property
    def odometry_status(self) -> OdometryStatus:
        return self.onboard.odometry.status(self.t)

    @property
    def gains(self) -> PidGains:
        return self.onboard.gains

    @property
    def duty(self) -> tuple[float, float]:
        """(left, right) duties in force, forward positive."""
        return self._duty

    # -- commands (take effect from the next control tick) ---------------------------------
    def command_velocity(self, vx_m_s: float, wz_rad_s: float) -> None:
        """Drive at vx m/s forward, wz rad/s CCW (MBOT_VEL_CMD)."""
        self.onboard.command_velocity(vx_m_s, wz_rad_s, self.t)

    def command_wheel_speeds(self, left_m_s: float, right_m_s: float) -> None:
        """Drive the wheels at these ground speeds, m/s forward (MBOT_MOTOR_VEL_CMD)."""
        self.onboard.command_wheel_speeds(left_m_s, right_m_s, self.t)

    def command_motion(
        self,
        kind: MotionKind | str,
        amount: float = 0.0,
        speed: float = 0.0,
        *,
        tolerance: float = 0.0,
        command_id: int = 0,
    ) -> None:
        """Start "forward amount m" or "turn amount rad" (or "stop"), run to completion."""
        k = MotionKind[kind.upper()] if isinstance(kind, str) else MotionKind(kind)
        cmd = MotionCommand.of(k, amount, speed=speed, tolerance=tolerance, id=command_id)
        self.onboard.command_motion(cmd, self.t)

    def stop(self) -> None:
        """Stop now."""
        self.onboard.stop(self.t)

    def set_gains(self, gains: PidGains) -> None:
        """New PID gains (PID_GAINS_SET)."""
        self.onboard.set_gains(gains)

    def reset_odometry(self, pose: Pose2D | None = None) -> None:
        """Put the odometry at `pose` (default the origin) (MBOT_ODOMETRY_RESET)."""
        self.onboard.reset_odometry(pose or Pose2D(t=self.t))

    def configure_odometry(self, **changes: float | bool) -> None:
        """Change odometry settings by `OdometryConfig` field name (ODOMETRY_CONFIG)."""
        self.onboard.odometry.configure(**changes)

    # -- stepping ---------------------------------------------------------------------------
    def advance(self, dt_s: float) -> SimOutput:
        """Run the sim for dt_s of sim time (rounded to whole physics steps, without drift)."""
        if not dt_s >= 0.0:
            raise ValueError(f"advance needs dt_s >= 0, got {dt_s}")
        out = SimOutput()
        self._target_steps += dt_s / self._dt
        while self._step < round(self._target_steps):
            self._physics_step(out)
        return out

    def run_motion(self, timeout_s: float = 30.0) -> SimOutput:
        """Advance until the running motion command ends (or timeout_s passes)."""
        out = SimOutput()
        deadline = self.t + timeout_s
        while self.onboard.motion.active and self.t < deadline:
            out.extend(self.advance(1.0 / self.config.onboard.control_rate_hz))
        return out

    def _physics_step(self, out: SimOutput) -> None:
        t = self.t
        plant = self.plant
        if self._step % self._steps_per_tick == 0:
            self._control_tick(t, out)
        self._step += 1
        t_next = self.t
        plant.step(self._dt, self._duty[0], self._duty[1], t_next)
        self.imu.observe(self._dt, plant.body_v_m_s, plant.body_w_rad_s)
        if self.lidar.observe(t_next, plant.pose.x, plant.pose.y, plant.theta_unwrapped_rad):
            scan = self.lidar.scan()
            if scan is not None:
                out.scans.append(scan)

    def _control_tick(self, t: float, out: SimOutput) -> None:
        enc = self.encoders.read(t, self.plant.wheel_angle_rad)
        imu = (
            self.imu.read(t)
            if self._step > 0
            else ImuReading.planar(t, self.imu.bias_rad_s, (0.0, 0.0, 9.80665), 0.0)
        )
        self.battery.drain(1.0 / self.config.onboard.control_rate_hz, self._duty)
        result = self.onboard.tick(enc, imu.gyro_z_rad_s)
        self._duty = (result.duty_left, result.duty_right)
        out.encoders.append(enc)
        out.imu.append(imu)
        out.odometry.append(result.odometry)
        out.truth.append(self.plant.pose)
        out.velocity.append(result.velocity)
        out.telemetry.append(result.telemetry)
        if (self._step // self._steps_per_tick) % self._analog_every == 0:
            out.analog.append(self.battery.read(t))
