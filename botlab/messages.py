"""One dataclass per LCM message the project uses (beside the geometry in `botlab.types`).

Every field of the wire message is here, in SI units with the unit in the name where it is not
obvious; times are seconds of the clock that stamped the message (`t`). `botlab.codec` holds the
one pair of converters per type. Status codes are the enums of `botlab.codes` (generated from the
`.lcm` constants). MBot wheel slots are named (left, right); the unused third slot of the MBot's
arrays is not kept (it is sent as 0). Pure: no LCM here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from botlab.codes import (
    DiagnosticLevel,
    ExplorationAction,
    ExplorationResult,
    ExplorationState,
    GuidanceState,
    MotionKind,
    MotionState,
    PlanCode,
    SlamMode,
)
from botlab.types import Pose2D

Vec3 = tuple[float, float, float]
Quaternion = tuple[float, float, float, float]
WheelPair = tuple[float, float]


@dataclass(frozen=True)
class BotTime:
    """MBOT_TIMESYNC (`timestamp_t`): the bot's clock.

    Attributes:
        t: The bot's time, s since the Unix epoch (sim time on the fake bot).
    """

    t: float


@dataclass(frozen=True)
class EncoderReading:
    """Raw quadrature counts, as on `MBOT_ENCODERS` (`mbot_encoders_t`; no polarity applied).

    On the fake bot, driving forward raises the left count and lowers the right one (the motors
    are mirror images).

    Attributes:
        t: Time of the reading, s.
        ticks_left: Cumulative left count.
        ticks_right: Cumulative right count.
        delta_left: Left counts since the previous reading.
        delta_right: Right counts since the previous reading.
        dt_s: Time since the previous reading, s (µs on the wire).
    """

    t: float
    ticks_left: int
    ticks_right: int
    delta_left: int
    delta_right: int
    dt_s: float


@dataclass(frozen=True)
class ImuReading:
    """One IMU sample, as on `MBOT_IMU` (`mbot_imu_t`).

    Attributes:
        t: Time of the sample, s.
        gyro_rad_s: (x, y, z) body rates, rad/s; z is the yaw rate, CCW positive.
        accel_m_s2: (x, y, z) specific force in the body frame, m/s².
        mag_ut: (x, y, z) magnetic field, µT.
        angles_rpy_rad: (roll, pitch, yaw) from the IMU's own filter, rad.
        angles_quat: The same attitude as a quaternion (w, x, y, z).
        temp_c: Temperature, °C.
    """

    t: float
    gyro_rad_s: Vec3
    accel_m_s2: Vec3
    mag_ut: Vec3 = (0.0, 0.0, 0.0)
    angles_rpy_rad: Vec3 = (0.0, 0.0, 0.0)
    angles_quat: Quaternion = (1.0, 0.0, 0.0, 0.0)
    temp_c: float = 25.0

    @classmethod
    def planar(
        cls, t: float, gyro_z_rad_s: float, accel_m_s2: Vec3, yaw_rad: float, temp_c: float = 25.0
    ) -> ImuReading:
        """A sample of a robot that only yaws (roll = pitch = 0, no magnetometer)."""
        half = 0.5 * yaw_rad
        return cls(
            t,
            (0.0, 0.0, gyro_z_rad_s),
            accel_m_s2,
            angles_rpy_rad=(0.0, 0.0, yaw_rad),
            angles_quat=(math.cos(half), 0.0, 0.0, math.sin(half)),
            temp_c=temp_c,
        )

    @property
    def gyro_z_rad_s(self) -> float:
        """Yaw rate, rad/s, CCW positive."""
        return self.gyro_rad_s[2]

    @property
    def yaw_rad(self) -> float:
        """Heading from the IMU's own integration, rad."""
        return self.angles_rpy_rad[2]


@dataclass(frozen=True)
class MotorVelocities:
    """Wheel speeds in the MBot's convention (`mbot_motor_vel_t`: MBOT_MOTOR_VEL, its _CMD).

    Attributes:
        t: Time, s.
        left_rad_s: Left wheel, rad/s; forward is positive.
        right_rad_s: Right wheel, rad/s; forward is negative (MBot Classic signs).
    """

    t: float
    left_rad_s: float
    right_rad_s: float


@dataclass(frozen=True)
class MotorPwm:
    """Motor duties in the MBot's raw signs (`mbot_motor_pwm_t`, MBOT_MOTOR_PWM).

    Attributes:
        t: Time, s.
        left: Left duty, −1 … 1, forward positive.
        right: Right duty, −1 … 1, forward negative.
    """

    t: float
    left: float
    right: float


@dataclass(frozen=True)
class AnalogReading:
    """The MBot's analog inputs (`mbot_analog_t`, MBOT_ANALOG_IN).

    Attributes:
        t: Time, s.
        volts: The four channels, V: [0..2] the analog inputs AIN 0-2, [3] the battery.
    """

    t: float
    volts: tuple[float, float, float, float]

    @property
    def battery_v(self) -> float:
        """The battery voltage (slot 3), V."""
        return self.volts[BATTERY_SLOT]


BATTERY_SLOT = 3
"""The slot of `mbot_analog_t.volts` that carries the battery voltage."""


@dataclass(frozen=True)
class WheelTelemetry:
    """Per-wheel controller state at one control tick (`wheel_telemetry_t`, WHEEL_TELEMETRY).

    Attributes:
        t: Time, s.
        setpoint_m_s: (left, right) wheel speed setpoints, m/s, forward positive.
        measured_m_s: (left, right) wheel speeds from the encoders, m/s, forward positive.
        duty: (left, right) motor duty applied, −1 … 1, forward positive (`command` on the wire).
        integrator: (left, right) PID integral term, duty units.
    """

    t: float
    setpoint_m_s: WheelPair
    measured_m_s: WheelPair
    duty: WheelPair
    integrator: WheelPair


@dataclass(frozen=True)
class WheelGains:
    """Gains of one wheel's speed loop (defaults: the fake bot's firmware).

    duty = trim · setpoint + kp · e + ki · ∫e dt + kd · de/dt, e in m/s.

    Attributes:
        kp: Duty per (m/s) of speed error.
        ki: Duty per m of integrated speed error.
        kd: Duty per (m/s²) of error rate.
        trim: Feed-forward duty per (m/s) of setpoint.
        integral_limit: Largest magnitude of the integral term, duty.
    """

    kp: float = 0.8
    ki: float = 12.0
    kd: float = 0.0
    trim: float = 1.6
    integral_limit: float = 0.4


@dataclass(frozen=True)
class PidGains:
    """Gains of both wheels (`pid_gains_t`: PID_GAINS reports them, PID_GAINS_SET sets them).

    Attributes:
        left: Left wheel.
        right: Right wheel.
        t: Time stamp, s.
    """

    left: WheelGains = field(default_factory=WheelGains)
    right: WheelGains = field(default_factory=WheelGains)
    t: float = 0.0


@dataclass(frozen=True)
class MotionCommand:
    """A "forward d" / "turn θ" / stop command (`motion_cmd_t`, MOTION_CMD).

    Attributes:
        kind: STOP, FORWARD or TURN.
        distance_m: FORWARD: signed distance, m.
        angle_rad: TURN: signed angle, rad, CCW positive.
        speed: Cruise speed, m/s (FORWARD) or rad/s (TURN); magnitude, 0 = default.
        tolerance: Completion tolerance, m or rad; 0 = default (5 cm, 1°).
        id: Echoed in MOTION_STATUS.
        t: Time stamp, s.
    """

    kind: MotionKind
    distance_m: float = 0.0
    angle_rad: float = 0.0
    speed: float = 0.0
    tolerance: float = 0.0
    id: int = 0
    t: float = 0.0

    @classmethod
    def of(
        cls,
        kind: MotionKind,
        amount: float = 0.0,
        *,
        speed: float = 0.0,
        tolerance: float = 0.0,
        id: int = 0,
        t: float = 0.0,
    ) -> MotionCommand:
        """A command of `kind` with `amount` in its field (m for FORWARD, rad for TURN)."""
        distance = amount if kind == MotionKind.FORWARD else 0.0
        angle = amount if kind == MotionKind.TURN else 0.0
        return cls(kind, distance, angle, speed, tolerance, id, t)

    @property
    def amount(self) -> float:
        """The distance (FORWARD, m) or the angle (TURN, rad); 0 for STOP."""
        if self.kind == MotionKind.FORWARD:
            return self.distance_m
        if self.kind == MotionKind.TURN:
            return self.angle_rad
        return 0.0


@dataclass(frozen=True)
class MotionStatus:
    """Progress of the current motion command (`motion_status_t`, MOTION_STATUS).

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
class OdometryCalibration:
    """Calibration sent to the bot (`odometry_config_t`, ODOMETRY_CONFIG); 0 keeps a value.

    Attributes:
        c_left: Left wheel calibration factor (multiplies the left distance); 0: keep.
        c_right: Right wheel calibration factor; 0: keep.
        track_m: Wheel separation, m; 0: keep.
        gyrodometry_enabled: Use the gyro's heading change when the wheels disagree with it.
        gyro_threshold_rad: Disagreement above which the gyro wins, rad; 0: keep.
        t: Time stamp, s.
    """

    c_left: float = 0.0
    c_right: float = 0.0
    track_m: float = 0.0
    gyrodometry_enabled: bool = True
    gyro_threshold_rad: float = 0.0
    t: float = 0.0


@dataclass(frozen=True)
class OdometryStatus:
    """What the odometry is doing (`odometry_status_t`, ODOMETRY_STATUS).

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


@dataclass(frozen=True)
class SimStatus:
    """The simulator's bookkeeping (`sim_status_t`, SIM_STATUS).

    Attributes:
        t: Sim time, s.
        world: World name or map YAML path.
        start: Start pose in the world frame (TRUE_POSE's frame).
        collisions: Wall contacts since the sim started.
        speed_factor: Requested sim speed (0: as fast as possible).
    """

    t: float
    world: str
    start: Pose2D
    collisions: int
    speed_factor: float


@dataclass(frozen=True)
class SlamReset:
    """Restart SLAM in a mode (`mbot_slam_reset_t`, MBOT_SYSTEM_RESET).

    Attributes:
        mode: The mode to run in.
        map_path: Map file to localize on (localization_only), or "".
        retain_pose: Keep the current pose (else start over from odometry).
        t: Time stamp, s.
    """

    mode: SlamMode
    map_path: str = ""
    retain_pose: bool = False
    t: float = 0.0


@dataclass(frozen=True)
class SlamStatus:
    """SLAM's mode (`slam_status_t`, SLAM_STATUS).

    Attributes:
        mode: The mode it runs in.
        map_path: The map file it localizes on, or "".
        t: Time stamp, s.
    """

    mode: SlamMode
    map_path: str = ""
    t: float = 0.0


@dataclass(frozen=True, eq=False)
class MapTiles:
    """Tiles of SLAM's growing map (`map_tiles_t`, SLAM_MAP_TILES): the ones that changed, and a
    few unchanged ones in turn for listeners that joined late or lost a message.

    Tile (tile_x[i], tile_y[i]) covers the cells [tile_x[i]·T, (tile_x[i] + 1)·T) ×
    [tile_y[i]·T, (tile_y[i] + 1)·T), T = `tile_cells`, counted from (origin_x_m, origin_y_m).

    Attributes:
        generation: Raised when the map is re-rendered (loop closure) or reset: a tile held from
            an older generation is stale.
        cleared: This generation is a new map (a reset): drop the older tiles at once (else keep
            showing them until `tile_count` tiles of this generation are in).
        tile_count: Tiles the map holds in all, this generation.
        origin_x_m: World x of the corner of tile (0, 0), m.
        origin_y_m: World y of the corner of tile (0, 0), m.
        cell_size_m: Side of one cell, m.
        tile_x: (N,) int32 tile columns.
        tile_y: (N,) int32 tile rows.
        cells: (N, T, T) int8 log-odds (-127 free ... +127 occupied, 0 unknown), row 0 = lowest y.
        t: Time of the map (its last scan), s.
    """

    generation: int
    cleared: bool
    tile_count: int
    origin_x_m: float
    origin_y_m: float
    cell_size_m: float
    tile_x: npt.NDArray[np.int32]
    tile_y: npt.NDArray[np.int32]
    cells: npt.NDArray[np.int8]
    t: float = 0.0

    @property
    def tile_cells(self) -> int:
        """Side of a tile, cells."""
        return int(self.cells.shape[1])

    def __len__(self) -> int:
        return int(self.tile_x.shape[0])


@dataclass(frozen=True)
class Path2D:
    """A path for guidance (`path2D_t`, CONTROLLER_PATH); empty means stop.

    Attributes:
        poses: Waypoints, map frame; the last one's heading is the goal heading.
        t: Time stamp, s.
    """

    poses: tuple[Pose2D, ...] = ()
    t: float = 0.0


@dataclass(frozen=True)
class PlannerRequest:
    """A goal for the planner (`planner_request_t`, PATH_REQUEST).

    Attributes:
        goal: Goal pose, map frame.
        require_plan: Ask for a plan even when one to this goal exists.
        t: Time stamp, s.
    """

    goal: Pose2D
    require_plan: bool = True
    t: float = 0.0


@dataclass(frozen=True)
class PlannerStatus:
    """The planner's answer to the last PATH_REQUEST or replan (`planner_status_t`).

    Attributes:
        result: What happened.
        goal: Goal planned to (moved to the nearest free cell if it was blocked), map frame.
        num_waypoints: Waypoints in the CONTROLLER_PATH published with this status.
        path_length_m: Length of that path, m.
        plan_time_ms: Time the plan took, ms.
        replans: Plans made for the current goal after the first.
        message: Human-readable reason.
        t: Time stamp, s.
    """

    result: PlanCode
    goal: Pose2D
    num_waypoints: int = 0
    path_length_m: float = 0.0
    plan_time_ms: float = 0.0
    replans: int = 0
    message: str = ""
    t: float = 0.0


@dataclass(frozen=True)
class GuidanceStatus:
    """What path following is doing (`guidance_status_t`, GUIDANCE_STATUS).

    Attributes:
        state: The tracker's state.
        goal: Final pose of the path being followed, map frame.
        distance_to_goal_m: Distance left to the goal, m (NaN: no goal).
        cross_track_m: Distance from the path, m.
        replan_requests: PATH_REQUESTs sent for the current goal.
        recoveries: Back-off / rotate manoeuvres for the current goal.
        message: Human-readable detail.
        t: Time stamp, s.
    """

    state: GuidanceState
    goal: Pose2D
    distance_to_goal_m: float = math.nan
    cross_track_m: float = 0.0
    replan_requests: int = 0
    recoveries: int = 0
    message: str = ""
    t: float = 0.0


@dataclass(frozen=True)
class ExplorationCommand:
    """Start or stop frontier exploration (`exploration_cmd_t`, EXPLORATION_CMD).

    Attributes:
        action: START or STOP.
        return_home: Drive back to the start pose when the map is complete.
        t: Time stamp, s.
    """

    action: ExplorationAction
    return_home: bool = False
    t: float = 0.0


@dataclass(frozen=True)
class ExplorationStatus:
    """Where the explorer is (`exploration_status_t`, EXPLORATION_STATUS).

    Attributes:
        state: Its state.
        status: How it is going.
        t: Time stamp, s.
    """

    state: ExplorationState
    status: ExplorationResult
    t: float = 0.0


@dataclass(frozen=True)
class ExplorationProgress:
    """The figures behind an exploration (`exploration_progress_t`, EXPLORATION_PROGRESS).

    Attributes:
        known_free_m2: Map area believed free (log-odds below the planner's free threshold), m².
        known_occupied_m2: Map area believed occupied (walls), m².
        frontiers: Reachable frontier clusters at the last selection.
        frontier_cells: Their frontier cells.
        goal_distance_m: Straight line from the robot to the current goal, m; NaN: no goal.
        goal_travel_m: Travel distance to the current frontier when it was chosen, m; NaN: none.
        goals_sent: Frontier goals requested so far.
        goals_dropped: Goals given up (unreachable, failed, timed out).
        elapsed_s: Time since START, s (bot clock); NaN once it is over.
        message: What the explorer does, in plain words.
        t: Time stamp, s (bot clock).
    """

    known_free_m2: float = 0.0
    known_occupied_m2: float = 0.0
    frontiers: int = 0
    frontier_cells: int = 0
    goal_distance_m: float = math.nan
    goal_travel_m: float = math.nan
    goals_sent: int = 0
    goals_dropped: int = 0
    elapsed_s: float = 0.0
    message: str = ""
    t: float = 0.0


@dataclass(frozen=True)
class Diagnostic:
    """One condition a BotLab process reports (`diagnostic_t`, DIAGNOSTICS), after ROS
    `diagnostic_msgs/DiagnosticStatus`; the ground station shows it as an alert.

    Attributes:
        source: The reporting process ("slam", "recorder", ...).
        name: The condition, the same across reports ("match", "disk", ...).
        level: How bad; OK: the condition is over.
        message: What is wrong, in plain words.
        occurrences: Times the condition has arisen so far (a rise is a new occurrence).
        keys: Names of the figures behind the message (SI units, the unit in the name).
        values: Their values, in the order of `keys`.
        t: Time stamp, s.
    """

    source: str
    name: str
    level: DiagnosticLevel
    message: str = ""
    occurrences: int = 0
    keys: tuple[str, ...] = ()
    values: tuple[float, ...] = ()
    t: float = 0.0

    def __post_init__(self) -> None:
        if len(self.keys) != len(self.values):
            raise ValueError(f"{len(self.keys)} keys for {len(self.values)} values")

    def figures(self) -> dict[str, float]:
        """The figures by name."""
        return dict(zip(self.keys, self.values, strict=True))


@dataclass(frozen=True)
class Particle:
    """One particle of a particle filter (`particle_t`).

    Attributes:
        pose: The particle's pose.
        parent_pose: Its pose at the previous update.
        weight: Its normalised weight.
    """

    pose: Pose2D
    parent_pose: Pose2D
    weight: float


@dataclass(frozen=True)
class Particles:
    """A particle set (`particles_t`, SLAM_PARTICLES).

    Attributes:
        particles: The particles.
        t: Time stamp, s.
    """

    particles: tuple[Particle, ...] = ()
    t: float = 0.0
