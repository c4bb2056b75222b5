"""LCM messages as Foxglove messages: the one conversion used by MCAP export and the live server.

Per LCM message, `FoxgloveConverter.convert` gives what to log:

- always the raw bytes on `/lcm/CHANNEL` (message encoding "lcm", schema the `.lcm` text);
- `LIDAR` as `foxglove.LaserScan` (frame `laser`), `SLAM_MAP` as `foxglove.Grid` (frame
  `map`), `SLAM_POSE` / `MBOT_ODOMETRY` / `TRUE_POSE` as `foxglove.PoseInFrame` (frames `map`,
  `odom`, `world`), `CONTROLLER_PATH` as `foxglove.PosesInFrame` (frame `map`), on `/CHANNEL`;
- transforms on `/tf` (`foxglove.FrameTransform`): odom → base_link from odometry, map → odom
  from SLAM (map → base_link when the log has no odometry), base_link → laser with each scan,
  and map (or odom) → world once ground truth can be aligned;
- every other known type as JSON with its JSON Schema, on `/CHANNEL`.

Header time stamps are the log (receive) time, the clock Foxglove plays by, so scans, poses and
transforms line up in Foxglove whatever clock the robot or the sim ran on; each message's own
`utime` stays in the raw and JSON forms.

Conventions: LaserScan beams are taken as evenly spread from the first angle to the last (the
raw channel keeps the exact angles); a range of 0 (no return) becomes +inf (REP 117). The Grid
has two int8 fields per cell: `occupancy` (ROS convention: -1 unknown, 0 free … 100 occupied,
which Foxglove draws with its map palette) and `log_odds` (the MBot value, -127 … 127).
Messages that do not decode are dropped from the decoded topics and counted; their raw bytes
are still logged.
"""

from __future__ import annotations

import functools
import math
import struct
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from foxglove.messages import (
    FrameTransform,
    Grid,
    LaserScan,
    PackedElementField,
    PackedElementFieldNumericType,
    Pose,
    PoseInFrame,
    PosesInFrame,
    Quaternion,
    Timestamp,
    Vector2,
    Vector3,
)

from botlab import channels as ch
from botlab import codec, jsonable
from botlab.alignment import TruthAlignment
from botlab.pose_timeline import PoseTimeline
from botlab.recording import wire
from botlab.types import LidarScan, OccupancyGrid, Pose2D

RAW_PREFIX = "/lcm/"
TF_TOPIC = "/tf"
LCM_ENCODING = "lcm"
"""Message and schema encoding of the raw channels (not in MCAP's registry: a custom one)."""

FRAME_MAP, FRAME_ODOM, FRAME_BASE, FRAME_LASER, FRAME_WORLD = (
    "map",
    "odom",
    "base_link",
    "laser",
    "world",
)
POSE_FRAMES: dict[str, str] = {
    ch.SLAM_POSE: FRAME_MAP,
    ch.MBOT_ODOMETRY: FRAME_ODOM,
    ch.TRUE_POSE: FRAME_WORLD,
}
GRID_FIELDS = (
    PackedElementField(name="occupancy", offset=0, type=PackedElementFieldNumericType.Int8),
    PackedElementField(name="log_odds", offset=1, type=PackedElementFieldNumericType.Int8),
)


@dataclass(frozen=True)
class TypedOut:
    """A Foxglove well-known message (`foxglove.messages.*`) for `topic`."""

    topic: str
    message: Any


@dataclass(frozen=True)
class JsonOut:
    """A JSON message for `topic`, with the JSON Schema of its channel."""

    topic: str
    schema: dict[str, Any]
    value: dict[str, Any]


@dataclass(frozen=True)
class RawOut:
    """The LCM bytes of a message for `topic`, with the name and `.lcm` text of its type."""

    topic: str
    schema_name: str
    definition: str
    data: bytes


Out = TypedOut | JsonOut | RawOut


def timestamp(time_ns: int) -> Timestamp:
    return Timestamp(time_ns // 1_000_000_000, time_ns % 1_000_000_000)


def yaw_quaternion(theta_rad: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(theta_rad / 2), w=math.cos(theta_rad / 2))


def planar_pose(pose: Pose2D) -> Pose:
    return Pose(position=Vector3(x=pose.x, y=pose.y, z=0.0), orientation=yaw_quaternion(pose.theta))


def transform(time_ns: int, parent: str, child: str, pose: Pose2D) -> FrameTransform:
    return FrameTransform(
        timestamp=timestamp(time_ns),
        parent_frame_id=parent,
        child_frame_id=child,
        translation=Vector3(x=pose.x, y=pose.y, z=0.0),
        rotation=yaw_quaternion(pose.theta),
    )


def laser_scan(scan: LidarScan, time_ns: int, frame: str = FRAME_LASER) -> LaserScan:
    """A scan as `foxglove.LaserScan`: beams sorted by angle, 0 (no return) → +inf."""
    order = np.argsort(scan.thetas_rad, kind="stable")
    thetas = scan.thetas_rad[order]
    ranges = np.where(scan.ranges_m[order] > 0, scan.ranges_m[order], math.inf)
    has_intensities = len(scan.intensities) == len(scan)
    intensities = scan.intensities[order] if has_intensities else np.zeros(0)
    return LaserScan(
        timestamp=timestamp(time_ns),
        frame_id=frame,
        pose=planar_pose(Pose2D()),
        start_angle=float(thetas[0]) if len(thetas) else 0.0,
        end_angle=float(thetas[-1]) if len(thetas) else 0.0,
        ranges=ranges.tolist(),
        intensities=intensities.astype(np.float64).tolist(),
    )


def occupancy_percent(cells: npt.NDArray[np.int8]) -> npt.NDArray[np.int8]:
    """MBot log-odds cells (-127 free … 127 occupied, 0 unknown) as ROS occupancy: -1 unknown,
    0 … 100 (the linear map `server.slam.mapio` uses for PGM images)."""
    percent = np.rint((cells.astype(np.float64) + 127.0) * (100.0 / 254.0)).astype(np.int8)
    return np.where(cells == 0, np.int8(-1), percent).astype(np.int8)


def grid_message(grid: OccupancyGrid, time_ns: int, frame: str = FRAME_MAP) -> Grid:
    """A map as `foxglove.Grid`: row 0 at the origin, 2 bytes per cell (occupancy, log_odds)."""
    packed = np.empty((grid.height, grid.width, 2), dtype=np.int8)
    packed[..., 0] = occupancy_percent(grid.cells)
    packed[..., 1] = grid.cells
    return Grid(
        timestamp=timestamp(time_ns),
        frame_id=frame,
        pose=planar_pose(Pose2D(grid.origin_x_m, grid.origin_y_m, 0.0)),
        column_count=grid.width,
        cell_size=Vector2(x=grid.cell_size_m, y=grid.cell_size_m),
        row_stride=2 * grid.width,
        cell_stride=2,
        fields=list(GRID_FIELDS),
        data=packed.tobytes(),
    )


def pose_in_frame(pose: Pose2D, time_ns: int, frame: str) -> PoseInFrame:
    return PoseInFrame(timestamp=timestamp(time_ns), frame_id=frame, pose=planar_pose(pose))


def poses_in_frame(poses: list[Pose2D], time_ns: int, frame: str = FRAME_MAP) -> PosesInFrame:
    return PosesInFrame(
        timestamp=timestamp(time_ns), frame_id=frame, poses=[planar_pose(p) for p in poses]
    )


def raw_out(channel: str, data: bytes) -> RawOut:
    """The raw form of one message; a type the project does not know gets a schema named by
    its fingerprint and no definition."""
    found = wire.codec_of(data) or wire.codec_for_channel(channel)
    if found is None:
        name = f"lcm.unknown.{bytes(data[:8]).hex()}"
        return RawOut(RAW_PREFIX + channel, name, "", data)
    lcm_type = found.lcm_type
    return RawOut(
        RAW_PREFIX + channel, wire.full_name(lcm_type), wire.definition_text(lcm_type), data
    )


@functools.cache
def json_schema(type_name: str) -> dict[str, Any]:
    """The JSON Schema of a message's dataclass (`botlab.jsonable`), as Foxglove wants it: an
    object at the top, titled with the LCM type's name (`lcmtypes.slam_status_t`)."""
    found = codec.codec_for(type_name)
    schema = jsonable.json_schema(found.py_type)
    defs = schema["$defs"]
    top = defs[found.py_type.__name__]
    return {
        "$schema": schema["$schema"],
        **top,
        "title": wire.full_name(found.lcm_type),
        "$defs": defs,
    }


def json_out(topic: str, data: bytes) -> JsonOut:
    """A message of any project type as JSON (raises ValueError for an unknown type)."""
    found = wire.codec_of(data)
    if found is None:
        raise ValueError(f"{topic}: unknown LCM type")
    return JsonOut(topic, json_schema(found.type_name), jsonable.to_jsonable(found.decode(data)))


@dataclass
class FoxgloveConverter:
    """Stateful (odometry for map → odom, truth alignment), pure: bytes in, messages out.

    Attributes:
        laser_offset_x_m: Forward offset of the lidar from base_link, m.
        include_raw: Also give the raw LCM bytes of every message.
        dropped: Messages that did not decode, per channel.
    """

    laser_offset_x_m: float = 0.0
    include_raw: bool = True
    dropped: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._odometry = PoseTimeline(max_gap_s=1.0, max_extrapolation_s=0.2, max_length=500)
        self._alignment = TruthAlignment()
        self._world_parent: str | None = None

    def convert(self, channel: str, data: bytes, time_ns: int) -> list[Out]:
        """What to log for one LCM message received at `time_ns` (ns since the epoch)."""
        outs: list[Out] = [raw_out(channel, data)] if self.include_raw else []
        try:
            outs += self._decoded(channel, data, time_ns)
        except (ValueError, struct.error, TypeError, OverflowError):
            self.dropped[channel] = self.dropped.get(channel, 0) + 1
        return outs

    def _decoded(self, channel: str, data: bytes, time_ns: int) -> list[Out]:
        topic = "/" + channel
        if channel == ch.LIDAR:
            scan = codec.SCAN.decode(data)
            laser = Pose2D(self.laser_offset_x_m, 0.0, 0.0)
            outs: list[Out] = [
                TypedOut(topic, laser_scan(scan, time_ns)),
                TypedOut(TF_TOPIC, transform(time_ns, FRAME_BASE, FRAME_LASER, laser)),
            ]
            return outs + self._world_transform(time_ns)
        if channel == ch.SLAM_MAP:
            return [TypedOut(topic, grid_message(codec.GRID.decode(data), time_ns))]
        if channel in POSE_FRAMES:
            return self._pose(channel, codec.POSE.decode(data), time_ns)
        if channel == ch.CONTROLLER_PATH:
            path = codec.PATH.decode(data)
            return [TypedOut(topic, poses_in_frame(list(path.poses), time_ns))]
        return [json_out(topic, data)]

    def _pose(self, channel: str, pose: Pose2D, time_ns: int) -> list[Out]:
        if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta)):
            raise ValueError(f"{channel}: pose is not finite")
        outs: list[Out] = [
            TypedOut("/" + channel, pose_in_frame(pose, time_ns, POSE_FRAMES[channel]))
        ]
        if channel == ch.MBOT_ODOMETRY:
            self._odometry.append(pose)
            self._alignment.on_reference(pose, "odometry")
            outs.append(TypedOut(TF_TOPIC, transform(time_ns, FRAME_ODOM, FRAME_BASE, pose)))
        elif channel == ch.SLAM_POSE:
            if self._alignment.on_reference(pose, "slam"):
                self._world_parent = None
            outs.append(TypedOut(TF_TOPIC, self._map_transform(pose, time_ns)))
        else:
            self._alignment.on_truth(pose)
        return outs + self._world_transform(time_ns, only_when_new=True)

    def _map_transform(self, slam: Pose2D, time_ns: int) -> FrameTransform:
        if len(self._odometry) == 0:
            return transform(time_ns, FRAME_MAP, FRAME_BASE, slam)
        odom = self._odometry.at(slam.t) or self._odometry.last
        assert odom is not None
        return transform(time_ns, FRAME_MAP, FRAME_ODOM, slam.compose(odom.inverse()))

    def _world_transform(self, time_ns: int, *, only_when_new: bool = False) -> list[Out]:
        """parent → world once truth is aligned (parent: map when aligned with SLAM, else odom);
        given again with every scan so that Foxglove has it after any seek."""
        aligned = self._alignment.map_from_world
        if aligned is None or self._alignment.source is None:
            return []
        parent = FRAME_MAP if self._alignment.source == "slam" else FRAME_ODOM
        if only_when_new and parent == self._world_parent:
            return []
        self._world_parent = parent
        return [TypedOut(TF_TOPIC, transform(time_ns, parent, FRAME_WORLD, aligned))]
