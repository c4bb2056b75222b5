"""Every LCM channel the project uses, with its type, nominal rate and direction.

This table is the one declaration of a channel: the README's channel table is made from it (a
test keeps the two equal), `botlab.codec.channel_codec` finds a channel's codec by its type, and
the ground station follows it: a channel with a `status` name is a node's status report, which
the server's intake keeps on its status board and every websocket client gets in its `status`
frame (and its snapshot), with no other list to edit (docs/server.md, "Adding to the server").
MBot channels keep the MBot's names and wire-identical types; BotLab's own channels carry
what the MBot lacks.
"""

from __future__ import annotations

from dataclasses import dataclass

from botlab.messages import AnalogReading

DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"


@dataclass(frozen=True)
class Channel:
    """One row of the channel table.

    Attributes:
        name: The LCM channel.
        type_name: Its LCM type (`lcmtypes/defs/TYPE.lcm`).
        rate: Nominal rate, in words.
        direction: Who publishes it, who listens.
        status: For a node's status report, its name on the ground station's status board
            (the `status` frame's field that carries its latest message); "" for the others.
        message: The dataclass of a type that has no codec in `botlab.codec`: the codec is then
            the mirror of the LCM type and this dataclass (same field names, `t` as `utime`);
            None when `botlab.codec` has the type's codec.
    """

    name: str
    type_name: str
    rate: str
    direction: str
    status: str = ""
    message: type | None = None


MBOT_ENCODERS = "MBOT_ENCODERS"
MBOT_IMU = "MBOT_IMU"
MBOT_ODOMETRY = "MBOT_ODOMETRY"
MBOT_ODOMETRY_RESET = "MBOT_ODOMETRY_RESET"
MBOT_VEL_CMD = "MBOT_VEL_CMD"
MBOT_VEL = "MBOT_VEL"
MBOT_MOTOR_VEL_CMD = "MBOT_MOTOR_VEL_CMD"
MBOT_MOTOR_VEL = "MBOT_MOTOR_VEL"
MBOT_MOTOR_PWM = "MBOT_MOTOR_PWM"
MBOT_ANALOG_IN = "MBOT_ANALOG_IN"
MBOT_TIMESYNC = "MBOT_TIMESYNC"
LIDAR = "LIDAR"
TRUE_POSE = "TRUE_POSE"
SLAM_POSE = "SLAM_POSE"
SLAM_MAP = "SLAM_MAP"
SLAM_MAP_TILES = "SLAM_MAP_TILES"
SLAM_TRAJECTORY = "SLAM_TRAJECTORY"
SLAM_STATUS = "SLAM_STATUS"
SLAM_PARTICLES = "SLAM_PARTICLES"
MBOT_SYSTEM_RESET = "MBOT_SYSTEM_RESET"
SLAM_INITIAL_POSE = "SLAM_INITIAL_POSE"
CONTROLLER_PATH = "CONTROLLER_PATH"
PATH_REQUEST = "PATH_REQUEST"
EXPLORATION_STATUS = "EXPLORATION_STATUS"
WHEEL_TELEMETRY = "WHEEL_TELEMETRY"
PID_GAINS = "PID_GAINS"
PID_GAINS_SET = "PID_GAINS_SET"
MOTION_CMD = "MOTION_CMD"
MOTION_STATUS = "MOTION_STATUS"
ODOMETRY_STATUS = "ODOMETRY_STATUS"
ODOMETRY_CONFIG = "ODOMETRY_CONFIG"
PLANNER_STATUS = "PLANNER_STATUS"
GUIDANCE_STATUS = "GUIDANCE_STATUS"
EXPLORATION_CMD = "EXPLORATION_CMD"
SIM_STATUS = "SIM_STATUS"
SIM_CLOCK = "SIM_CLOCK"
EXPLORATION_PROGRESS = "EXPLORATION_PROGRESS"
DIAGNOSTICS = "DIAGNOSTICS"

CHANNELS: tuple[Channel, ...] = (
    Channel(MBOT_ENCODERS, "mbot_encoders_t", "50 Hz", "bot →"),
    Channel(MBOT_IMU, "mbot_imu_t", "50 Hz", "bot →"),
    Channel(MBOT_ODOMETRY, "pose2D_t", "50 Hz", "bot →"),
    Channel(MBOT_VEL, "twist2D_t", "50 Hz", "bot →"),
    Channel(MBOT_MOTOR_VEL, "mbot_motor_vel_t", "50 Hz", "bot →"),
    Channel(MBOT_MOTOR_PWM, "mbot_motor_pwm_t", "50 Hz", "bot →"),
    Channel(
        MBOT_ANALOG_IN,
        "mbot_analog_t",
        "10 Hz (fake bot; the MBot: every loop tick)",
        "bot →",
        message=AnalogReading,
    ),
    Channel(MBOT_TIMESYNC, "timestamp_t", "1 Hz", "bot → (fake bot only; never the server)"),
    Channel(LIDAR, "lidar_t", "8 Hz", "bot →"),
    Channel(TRUE_POSE, "pose2D_t", "50 Hz", "sim →"),
    Channel(SIM_STATUS, "sim_status_t", "1 Hz", "sim →", status="sim"),
    Channel(SIM_CLOCK, "timestamp_t", "every step (50 Hz)", "sim → (`--publish-clock`)"),
    Channel(WHEEL_TELEMETRY, "wheel_telemetry_t", "50 Hz", "bot →"),
    Channel(PID_GAINS, "pid_gains_t", "1 Hz and on change", "bot →"),
    Channel(MOTION_STATUS, "motion_status_t", "10 Hz", "bot →"),
    Channel(ODOMETRY_STATUS, "odometry_status_t", "10 Hz", "bot →", status="odometry"),
    Channel(MBOT_VEL_CMD, "twist2D_t", "as sent", "→ bot"),
    Channel(MBOT_MOTOR_VEL_CMD, "mbot_motor_vel_t", "as sent", "→ bot"),
    Channel(MBOT_ODOMETRY_RESET, "pose2D_t", "as sent", "→ bot"),
    Channel(PID_GAINS_SET, "pid_gains_t", "as sent", "→ bot"),
    Channel(MOTION_CMD, "motion_cmd_t", "as sent", "→ bot"),
    Channel(ODOMETRY_CONFIG, "odometry_config_t", "as sent", "→ bot"),
    Channel(SLAM_POSE, "pose2D_t", "scan rate", "SLAM →"),
    Channel(SLAM_MAP, "occupancy_grid_t", "1 Hz, less when large; unchanged: every 5 s", "SLAM →"),
    Channel(SLAM_MAP_TILES, "map_tiles_t", "2 Hz, 10 Hz while catching up", "SLAM →"),
    Channel(SLAM_TRAJECTORY, "path2D_t", "after a loop closure", "SLAM →"),
    Channel(SLAM_STATUS, "slam_status_t", "1 Hz", "SLAM →", status="slam"),
    Channel(MBOT_SYSTEM_RESET, "mbot_slam_reset_t", "as sent", "→ SLAM"),
    Channel(SLAM_INITIAL_POSE, "pose2D_t", "as sent", "→ SLAM (relocalize there, map kept)"),
    Channel(PATH_REQUEST, "planner_request_t", "as sent", "→ planner"),
    Channel(CONTROLLER_PATH, "path2D_t", "on replan", "planner → guidance"),
    Channel(PLANNER_STATUS, "planner_status_t", "per plan", "planner →", status="planner"),
    Channel(GUIDANCE_STATUS, "guidance_status_t", "10 Hz", "guidance →", status="guidance"),
    Channel(EXPLORATION_CMD, "exploration_cmd_t", "as sent", "→ explorer"),
    Channel(EXPLORATION_STATUS, "exploration_status_t", "1 Hz", "explorer →", status="exploration"),
    Channel(
        EXPLORATION_PROGRESS,
        "exploration_progress_t",
        "1 Hz",
        "explorer →",
        status="exploration_progress",
    ),
    Channel(DIAGNOSTICS, "diagnostic_t", "on change, 1 Hz while not OK", "any BotLab node →"),
)


def status_channels() -> tuple[Channel, ...]:
    """The nodes' status reports (the channels with a `status` name), in table order."""
    return tuple(c for c in CHANNELS if c.status)


def channel_table_markdown() -> str:
    """The channel table as the README shows it."""
    lines = ["| channel | type | rate | direction |", "|---|---|---|---|"]
    lines += [f"| `{c.name}` | `{c.type_name}` | {c.rate} | {c.direction} |" for c in CHANNELS]
    return "\n".join(lines)
