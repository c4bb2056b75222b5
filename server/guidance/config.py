"""Settings of the path tracker (`server.guidance.follow`), with units and defaults."""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True, kw_only=True)
class MonitorConfig:
    """Settings of the LIDAR collision monitor (`server.guidance.monitor`). SI units.

    Attributes:
        enabled: False: commands go out unchecked.
        footprint_radius_m: Radius of the robot's disc footprint (MaeBot), m.
        collision_margin_m: The swept disc is the footprint grown by this: LIDAR noise, the
            footprint not quite a disc, m.
        min_clearance_m: A point already within the margin stops the robot only when the motion
            would bring it this close to the footprint, m.
        blocked_distance_m: Less free distance than this along the command's arc is blocked:
            the robot only turns (and asks for a new path), m.
        decel_m_s2: Deceleration the speed cap plans to stop with, m/s² (below the tracker's
            braking limit, so the robot can follow it).
        latency_s: Time from a scan to the wheels acting on a command (the control period,
            motor lag), s: the distance covered in it is kept free too.
        memory_s: LIDAR returns are remembered this long, s.
        lidar_min_range_m: The LIDAR sees nothing closer than this, m: remembered returns that
            close to the sensor are kept until the robot moves away from them.
        lidar_mount_x_m: Sensor position ahead of the robot's centre, m.
        lidar_mount_y_m: Sensor position left of the robot's centre, m.
    """

    enabled: bool = True
    footprint_radius_m: float = 0.055
    collision_margin_m: float = 0.03
    min_clearance_m: float = 0.02
    blocked_distance_m: float = 0.01
    decel_m_s2: float = 1.0
    latency_s: float = 0.1
    memory_s: float = 1.0
    lidar_min_range_m: float = 0.15
    lidar_mount_x_m: float = 0.0
    lidar_mount_y_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("footprint_radius_m", "decel_m_s2", "memory_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"MonitorConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("min_clearance_m", "blocked_distance_m", "latency_s", "lidar_min_range_m"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"MonitorConfig.{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.min_clearance_m <= self.collision_margin_m:
            raise ValueError("MonitorConfig: need 0 <= min_clearance_m <= collision_margin_m")


@dataclass(frozen=True, kw_only=True)
class GuidanceConfig:
    """Limits, gains and thresholds of the path follower. SI units unless a name says otherwise.

    Attributes:
        max_speed_m_s: Forward speed limit, m/s.
        min_speed_m_s: Slowest forward speed while driving (beats the motors' deadband), m/s.
        max_reverse_speed_m_s: Reverse speed used when backing off in a recovery, m/s.
        max_angular_speed_rad_s: Turn rate limit, rad/s.
        min_angular_speed_rad_s: Slowest turn rate while turning in place, rad/s.
        max_accel_m_s2: Forward acceleration limit of the command (and the rate the braking
            profiles plan with), m/s².
        max_brake_m_s2: How fast the command may slow down, m/s²: faster than it speeds up, so
            a new path that leaves at an angle (a goal switch, a replan around a wall the map
            just showed) is not met by sliding on along the old heading.
        max_angular_accel_rad_s2: Angular acceleration limit of the command, rad/s².
        lookahead_min_m: Pure-pursuit lookahead at standstill, m.
        lookahead_time_s: Lookahead grows by speed × this, s.
        lookahead_max_m: Largest lookahead, m.
        turn_in_place_angle_rad: Path vertices that turn more than this are corners the robot
            brakes for and stops at, rad.
        heading_error_turn_rad: A heading error to the lookahead point above this turns in
            place (at a corner, or when a new path starts off to the side), rad.
        bend_angle_rad: The lookahead point stops at path vertices that turn more than this (the
            robot does not cut the inside of the bend) and the robot slows for them, rad.
        new_path_turn_rad: A new path whose lookahead point lies more than this off the heading
            is joined by stopping and turning in place (a lower bar than
            `heading_error_turn_rad`): arcing onto it at speed runs wide of it, and a new path
            often turns away from a wall the map has just shown, rad.
        slow_heading_error_rad: Above this heading error to the lookahead point the speed
            falls linearly, to `corner_speed_m_s` at `heading_error_turn_rad`: pure pursuit's
            arc onto a path that leaves at an angle runs wide at speed, rad.
        turn_exit_angle_rad: Turning in place ends when the heading error falls below this, rad.
        turn_gain_per_s: Turn rate per radian of heading error when turning in place, 1/s.
        corner_reach_m: A corner vertex counts as passed within this distance, m.
        corner_speed_m_s: Speed at which the robot arrives at a corner it turns at, m/s.
        approach_gain_per_s: Near the goal the speed is at most this × distance to the goal, 1/s.
        goal_tolerance_m: Position tolerance at the goal (the seed's 5 cm), m.
        goal_heading_tolerance_rad: Heading tolerance at the goal (the seed's 1°), rad.
        goal_leave_factor: While aligning the heading, drifting farther than this × the position
            tolerance from the goal resumes driving (hysteresis).
        stale_pose_timeout_s: A pose older than this (on the clock passed to `step`) is not driven
            on: the robot stops and waits, s. (The node carries the last SLAM fix forward with
            odometry, so a few missed scans do not stop the robot; see `carry_max_s` for a
            silent SLAM.)
        carry_max_s: A SLAM fix up to this old is still driven on when the node has carried it
            forward by fresh odometry (dead reckoning), at no more than `carry_speed_m_s`;
            older, the robot stops and waits. At most `stale_pose_timeout_s` disables it, s.
        carry_max_m: ... and only while the odometry has run at most this far since the fix, m.
        carry_speed_m_s: Speed limit while driving on a carried pose, m/s.
        max_dt_s: Longest step used for the acceleration limits (after a pause), s.
        stray_distance_m: Farther than this from the path asks for a replan, m.
        replan_min_interval_s: Shortest time between two replan requests, s.
        stuck_time_s: No progress for this long while driving means stuck, s.
        stuck_distance_m: Moving at least this far counts as progress, m.
        stuck_progress_share: ... and at least this share of the distance commanded since the
            last progress (the sum of |vx|·dt): a robot pushing against a wall, its pose
            jittering by a few cm, is not making progress.
        stuck_angle_rad: Turning at least this much counts as progress while turning to the
            goal heading (elsewhere progress is translation), rad.
        backoff_distance_m: A recovery first drives backwards this far, m.
        backoff_timeout_s: ... or for at most this long, s.
        recovery_rotate_timeout_s: Then it turns towards the path for at most this long, s.
        max_recoveries: After this many recoveries for one goal the goal fails.
        search_window: Path segments searched ahead of the current one for the closest point.
        pose_jump_replan_m: A pose correction (a SLAM loop closure) that moves the robot this
            far asks for a new path from the corrected pose, m.
        pose_jump_replan_rad: ... or that turns it this much, rad.
        pose_jump_stop_m: A correction this large also stops the robot until the new path
            comes (or `pose_jump_hold_s` passes): the old path is in the old map's frame, m.
        pose_jump_stop_rad: ... or one that turns it this much, rad.
        pose_jump_hold_s: Longest stop after a large pose jump, s.
        monitor: The LIDAR collision monitor's settings.
    """

    max_speed_m_s: float = 0.3
    min_speed_m_s: float = 0.03
    max_reverse_speed_m_s: float = 0.1
    max_angular_speed_rad_s: float = 1.8
    min_angular_speed_rad_s: float = 0.15
    max_accel_m_s2: float = 0.8
    max_brake_m_s2: float = 2.0
    max_angular_accel_rad_s2: float = 6.0
    lookahead_min_m: float = 0.12
    lookahead_time_s: float = 0.6
    lookahead_max_m: float = 0.35
    turn_in_place_angle_rad: float = math.radians(45.0)
    heading_error_turn_rad: float = math.radians(60.0)
    new_path_turn_rad: float = math.radians(25.0)
    slow_heading_error_rad: float = math.radians(15.0)
    turn_exit_angle_rad: float = math.radians(10.0)
    bend_angle_rad: float = math.radians(10.0)
    turn_gain_per_s: float = 4.0
    corner_reach_m: float = 0.05
    corner_speed_m_s: float = 0.06
    approach_gain_per_s: float = 3.0
    goal_tolerance_m: float = 0.05
    goal_heading_tolerance_rad: float = math.radians(1.0)
    goal_leave_factor: float = 2.0
    stale_pose_timeout_s: float = 1.0
    carry_max_s: float = 5.0
    carry_max_m: float = 1.0
    carry_speed_m_s: float = 0.15
    max_dt_s: float = 0.2
    stray_distance_m: float = 0.15
    replan_min_interval_s: float = 2.0
    stuck_time_s: float = 4.0
    stuck_distance_m: float = 0.05
    stuck_progress_share: float = 0.5
    stuck_angle_rad: float = 0.3
    backoff_distance_m: float = 0.1
    backoff_timeout_s: float = 2.0
    recovery_rotate_timeout_s: float = 4.0
    max_recoveries: int = 5
    search_window: int = 3
    pose_jump_replan_m: float = 0.1
    pose_jump_replan_rad: float = 0.1
    pose_jump_stop_m: float = 0.3
    pose_jump_stop_rad: float = 0.3
    pose_jump_hold_s: float = 2.0
    monitor: MonitorConfig = field(default_factory=MonitorConfig)

    def __post_init__(self) -> None:
        positive = (
            "max_speed_m_s",
            "max_angular_speed_rad_s",
            "max_accel_m_s2",
            "max_brake_m_s2",
            "max_angular_accel_rad_s2",
            "lookahead_min_m",
            "goal_tolerance_m",
            "goal_heading_tolerance_rad",
            "stale_pose_timeout_s",
            "max_dt_s",
            "stuck_time_s",
            "pose_jump_replan_m",
            "pose_jump_replan_rad",
            "carry_speed_m_s",
        )
        for name in positive:
            if not getattr(self, name) > 0.0:
                raise ValueError(f"GuidanceConfig.{name} must be > 0, got {getattr(self, name)}")
        if not 0.0 <= self.min_speed_m_s <= self.max_speed_m_s:
            raise ValueError("GuidanceConfig.min_speed_m_s must be in [0, max_speed_m_s]")
        if not 0.0 < self.turn_exit_angle_rad < self.turn_in_place_angle_rad < math.pi:
            raise ValueError("need 0 < turn_exit_angle_rad < turn_in_place_angle_rad < pi")
        if not self.turn_exit_angle_rad < self.heading_error_turn_rad < math.pi:
            raise ValueError("need turn_exit_angle_rad < heading_error_turn_rad < pi")
        if not self.turn_exit_angle_rad <= self.new_path_turn_rad <= self.heading_error_turn_rad:
            raise ValueError(
                "need turn_exit_angle_rad <= new_path_turn_rad <= heading_error_turn_rad"
            )
        if not 0.0 <= self.slow_heading_error_rad < self.heading_error_turn_rad:
            raise ValueError("need 0 <= slow_heading_error_rad < heading_error_turn_rad")
        if not (self.carry_max_s >= 0.0 and self.carry_max_m >= 0.0):
            raise ValueError("GuidanceConfig.carry_max_s and carry_max_m must be >= 0")
        if self.lookahead_max_m < self.lookahead_min_m:
            raise ValueError("GuidanceConfig.lookahead_max_m must be >= lookahead_min_m")
        jump_stop = (self.pose_jump_stop_m, self.pose_jump_stop_rad)
        if not (
            jump_stop[0] >= self.pose_jump_replan_m and jump_stop[1] >= self.pose_jump_replan_rad
        ):
            raise ValueError(
                "GuidanceConfig: the pose-jump stop thresholds must be >= the replan ones"
            )


SEED = GuidanceConfig(
    turn_in_place_angle_rad=math.radians(2.0),
    heading_error_turn_rad=math.radians(2.0),
    new_path_turn_rad=math.radians(2.0),
    slow_heading_error_rad=math.radians(1.0),
    turn_exit_angle_rad=math.radians(1.0),
    bend_angle_rad=math.radians(1.0),
    lookahead_min_m=0.05,
    lookahead_time_s=0.0,
    lookahead_max_m=0.05,
)
"""The seed's guidance: turn on the spot until within 1° of the way on, then drive towards a
point 5 cm ahead; every bend of more than 2° is a stop and a turn; at the goal 5 cm and 1° (the
defaults). The seed drove 5 cm motion commands one after another and waited on timeouts between
them; this keeps its geometry (5 cm steps, 1° turns) without the waits, so the comparison with
the default's pure pursuit is about the path, not the pauses."""

PRESETS: dict[str, GuidanceConfig] = {"default": GuidanceConfig(), "seed": SEED}
"""Named guidance settings (`botlab node guidance --preset NAME`)."""
