"""The one place LCM messages become dataclasses and back (µs ↔ s at this boundary).

Each LCM type has one `Codec` (a pair of converters, `to_lcm` / `from_lcm`, and bytes-level
`encode` / `decode`), registered by type name in `REGISTRY`. Most are `mirror`s: their converters
copy the dataclass's fields to the wire fields of the same names, so a field added to a `.lcm`
and to its dataclass needs nothing here. Hand-written pairs remain where the wire is not a mirror
(numpy arrays, the MBot's per-slot wheel arrays, per-wheel gains) or hot (poses).
`tests/test_codec.py` round-trips every type of `lcmtypes/defs/` through its codec, so a new
`.lcm` without one fails. A codec is what `Bus.subscribe` takes: handlers receive dataclasses
(`botlab.types`, `botlab.messages`).

    bus.subscribe(SLAM_POSE, codec.POSE, on_pose)        # on_pose(pose: Pose2D)
    bus.send(MBOT_VEL_CMD, codec.TWIST, Twist2D(0.2, 0.0, t))
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import lcmtypes
from botlab.channels import CHANNELS, Channel
from botlab.codec.bot import (
    BOT_TIME,
    ENCODERS,
    IMU,
    MOTION_CMD,
    MOTION_STATUS,
    MOTOR_PWM,
    MOTOR_VELOCITIES,
    ODOMETRY_CALIBRATION,
    ODOMETRY_STATUS,
    PID_GAINS,
    SIM_STATUS,
    WHEEL_TELEMETRY,
)
from botlab.codec.core import (
    FLOAT32_MAX,
    REGISTRY,
    US_PER_S,
    Codec,
    codec_for,
    mirror,
    s_to_us,
    us_to_s,
)
from botlab.codec.geometry import (
    GRID,
    MAP_TILES,
    PATH,
    POSE,
    SCAN,
    TWIST,
    grid_from_bytes,
    grid_from_lcm,
    grid_to_bytes,
    grid_to_lcm,
    pose_from_lcm,
    pose_to_lcm,
    scan_from_bytes,
    scan_from_lcm,
    scan_to_lcm,
    tiles_from_bytes,
    tiles_from_lcm,
    tiles_to_bytes,
    tiles_to_lcm,
    twist_from_lcm,
    twist_to_lcm,
)
from botlab.codec.nodes import (
    DIAGNOSTIC,
    EXPLORATION_CMD,
    EXPLORATION_PROGRESS,
    EXPLORATION_STATUS,
    GUIDANCE_STATUS,
    PARTICLE,
    PARTICLES,
    PLANNER_REQUEST,
    PLANNER_STATUS,
    SLAM_RESET,
    SLAM_STATUS,
)


def mirror_declared(channels: Iterable[Channel]) -> None:
    """Register the codecs of the channels that name their dataclass (`Channel.message`) and
    whose type has no codec yet: the mirror of the LCM type and the dataclass."""
    for channel in channels:
        if channel.message is not None and channel.type_name not in REGISTRY:
            mirror(getattr(lcmtypes, channel.type_name), channel.message)


mirror_declared(CHANNELS)
_CHANNEL_TYPES = {c.name: c.type_name for c in CHANNELS}


def channel_codec(channel: str) -> Codec[Any]:
    """The codec of a channel of `botlab.channels.CHANNELS` (KeyError for other channels)."""
    return REGISTRY[_CHANNEL_TYPES[channel]]


def channel_type_name(channel: str) -> str | None:
    """The LCM type name the channel table gives `channel`, or None for a channel not in it."""
    return _CHANNEL_TYPES.get(channel)


__all__ = [
    "BOT_TIME",
    "DIAGNOSTIC",
    "ENCODERS",
    "EXPLORATION_CMD",
    "EXPLORATION_PROGRESS",
    "EXPLORATION_STATUS",
    "FLOAT32_MAX",
    "GRID",
    "GUIDANCE_STATUS",
    "IMU",
    "MAP_TILES",
    "MOTION_CMD",
    "MOTION_STATUS",
    "MOTOR_PWM",
    "MOTOR_VELOCITIES",
    "ODOMETRY_CALIBRATION",
    "ODOMETRY_STATUS",
    "PARTICLE",
    "PARTICLES",
    "PATH",
    "PID_GAINS",
    "PLANNER_REQUEST",
    "PLANNER_STATUS",
    "POSE",
    "REGISTRY",
    "SCAN",
    "SIM_STATUS",
    "SLAM_RESET",
    "SLAM_STATUS",
    "TWIST",
    "US_PER_S",
    "WHEEL_TELEMETRY",
    "Codec",
    "channel_codec",
    "channel_type_name",
    "codec_for",
    "grid_from_bytes",
    "grid_from_lcm",
    "grid_to_bytes",
    "grid_to_lcm",
    "mirror",
    "mirror_declared",
    "pose_from_lcm",
    "pose_to_lcm",
    "s_to_us",
    "scan_from_bytes",
    "scan_from_lcm",
    "scan_to_lcm",
    "tiles_from_bytes",
    "tiles_from_lcm",
    "tiles_to_bytes",
    "tiles_to_lcm",
    "twist_from_lcm",
    "twist_to_lcm",
    "us_to_s",
]
