"""Other logs into LCM event logs of the MBot types, so they replay and export like recordings.

- BreezySLAM `.dat` and CARMEN logs (read by `server.slam.logs`; `.gz` is unpacked first):
  each scan becomes a `LIDAR` lidar_t, the odometry at its time an `MBOT_ODOMETRY` pose2D_t,
  ground truth (if the log has it) a `TRUE_POSE`; log times are the scans' times.
- MCAP: raw LCM channels (`/lcm/NAME`, encoding "lcm") are copied byte for byte; other topics
  in Foxglove's schemas are turned back into MBot types (LaserScan → lidar_t, Grid →
  occupancy_grid_t, PoseInFrame → pose2D_t, PosesInFrame → path2D_t), and JSON topics whose
  schema names an LCM type (`lcmtypes.X`, as BotLab exports them) into that type. Transforms
  and anything else are skipped and counted. Log times are the MCAP log times.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gzip
import json
import math
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from botlab import channels as ch
from botlab import codec, jsonable
from botlab.codec import s_to_us
from botlab.messages import Path2D
from botlab.recording import wire
from botlab.recording.eventlog import EventLogWriter
from botlab.recording.foxglove_convert import LCM_ENCODING, RAW_PREFIX
from botlab.types import LidarScan, OccupancyGrid, Pose2D

SourceKind = Literal["dat", "carmen", "mcap"]
ROLE_OF_SCHEMA = {
    "foxglove.LaserScan": ch.LIDAR,
    "foxglove.Grid": ch.SLAM_MAP,
    "foxglove.PosesInFrame": ch.CONTROLLER_PATH,
}
ROLE_OF_POSE_FRAME = {"odom": ch.MBOT_ODOMETRY, "map": ch.SLAM_POSE, "world": ch.TRUE_POSE}
KNOWN_CHANNELS = frozenset(c.name for c in ch.CHANNELS)


@dataclass
class ConvertResult:
    """What a conversion wrote.

    Attributes:
        path: The LCM log written.
        messages: Events written per LCM channel.
        skipped: Source messages not converted, per source topic (or reason).
        slam_params: For scan logs: the `--param NAME=VALUE` settings that make
            `botlab slam run` on the LCM log use the source sensor's SLAM config.
    """

    path: Path
    messages: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, int] = field(default_factory=dict)
    slam_params: list[str] = field(default_factory=list)


def detect_source(path: Path) -> SourceKind:
    name = path.name.lower().removesuffix(".gz")
    if name.endswith(".mcap"):
        return "mcap"
    return "dat" if name.endswith(".dat") else "carmen"


def convert(source: str | Path, out: str | Path, kind: SourceKind | None = None) -> ConvertResult:
    """Convert `source` into the LCM log `out` (which must not exist).

    Raises:
        FileExistsError: when `out` exists.
        server.slam.logs.LogFormatError, ValueError: when the source cannot be read.
    """
    source, out = Path(source), Path(out)
    kind = kind or detect_source(source)
    if out.exists():
        raise FileExistsError(f"{out} exists")
    with out.open("xb") as file:
        writer = EventLogWriter(file)
        result = ConvertResult(out)
        try:
            if kind == "mcap":
                _mcap_events(source, writer, result)
            else:
                _scan_log_events(source, kind, writer, result)
        finally:
            writer.close()
    return result


def _write(
    writer: EventLogWriter, result: ConvertResult, t_us: int, channel: str, data: bytes
) -> None:
    writer.write(t_us, channel, data)
    result.messages[channel] = result.messages.get(channel, 0) + 1


# --- .dat and CARMEN -------------------------------------------------------------------------


def _scan_log_events(
    source: Path, kind: Literal["dat", "carmen"], writer: EventLogWriter, result: ConvertResult
) -> None:
    from server.slam.config import MAEBOT_NODE
    from server.slam.logs import read_log

    with unpacked(source) as path:
        log = read_log(path, kind)
    for record in log:
        t_us = s_to_us(record.scan.t)
        if record.odom is not None:
            odom = dataclasses.replace(record.odom, t=record.scan.t)
            _write(writer, result, t_us, ch.MBOT_ODOMETRY, codec.POSE.encode(odom))
        if record.truth is not None:
            _write(writer, result, t_us, ch.TRUE_POSE, codec.POSE.encode(record.truth))
        _write(writer, result, t_us, ch.LIDAR, codec.SCAN.encode(record.scan))
    base = MAEBOT_NODE
    result.slam_params = [
        f"{f.name}={_param_text(getattr(log.config, f.name))}"
        for f in dataclasses.fields(log.config)
        if getattr(log.config, f.name) != getattr(base, f.name)
    ]


def _param_text(value: object) -> str:
    return format(value, ".6g") if isinstance(value, float) else str(value)


@contextlib.contextmanager
def unpacked(path: Path) -> Iterator[Path]:
    """The path itself, or a temporary unpacked copy of a `.gz` file."""
    if path.suffix.lower() != ".gz":
        yield path
        return
    with tempfile.TemporaryDirectory(prefix="botlab-convert-") as folder:
        target = Path(folder) / path.name[: -len(".gz")]
        with gzip.open(path, "rb") as packed, target.open("wb") as plain:
            shutil.copyfileobj(packed, plain)
        yield target


# --- MCAP ------------------------------------------------------------------------------------


def _mcap_events(source: Path, writer: EventLogWriter, result: ConvertResult) -> None:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    factory = DecoderFactory()
    with source.open("rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        channels = summary.channels.values() if summary is not None else []
        raw = {c.topic[len(RAW_PREFIX) :] for c in channels if c.message_encoding == LCM_ENCODING}
        names = _ChannelNames(raw)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            t_us = message.log_time // 1000
            if channel.message_encoding == LCM_ENCODING:
                name = channel.topic.removeprefix(RAW_PREFIX)
                _write(writer, result, t_us, name, message.data)
                continue
            if channel.topic.lstrip("/") in raw:
                continue  # the raw bytes of this channel are in the file: they win
            try:
                converted = _from_foxglove(schema, channel, message.data, factory, names)
            except (ValueError, TypeError, KeyError):
                converted = None
            if converted is None:
                result.skipped[channel.topic] = result.skipped.get(channel.topic, 0) + 1
                continue
            _write(writer, result, t_us, *converted)


class _ChannelNames:
    """LCM channel names for MCAP topics: the topic's own name when the channel table knows it,
    else the MBot role of its schema (the first such topic only), else the topic's name."""

    def __init__(self, taken: set[str]) -> None:
        self._taken = set(taken)
        self._by_topic: dict[str, str] = {}

    def name(self, topic: str, role: str | None) -> str:
        if topic in self._by_topic:
            return self._by_topic[topic]
        own = topic.strip("/").replace("/", "_") or "UNNAMED"
        name = own
        if own not in KNOWN_CHANNELS and role is not None and role not in self._taken:
            name = role
        self._taken.add(name)
        self._by_topic[topic] = name
        return name


def _from_foxglove(
    schema: Any, channel: Any, data: bytes, factory: Any, names: _ChannelNames
) -> tuple[str, bytes] | None:
    if channel.message_encoding == "json":
        found = wire.codec_named(schema.name) if schema is not None else None
        if found is None:
            return None
        value = jsonable.from_jsonable(found.py_type, json.loads(data))
        return names.name(channel.topic, None), found.encode(value)
    if channel.message_encoding != "protobuf" or schema is None:
        return None
    decode = factory.decoder_for("protobuf", schema)
    if decode is None:
        return None
    value = decode(data)
    if schema.name == "foxglove.PoseInFrame":
        role = ROLE_OF_POSE_FRAME.get(value.frame_id)
        pose = _pose2d(value.pose, _time_s(value.timestamp))
        return names.name(channel.topic, role), codec.POSE.encode(pose)
    role = ROLE_OF_SCHEMA.get(schema.name)
    if role is None:
        return None
    t_s = _time_s(value.timestamp)
    name = names.name(channel.topic, role)
    if schema.name == "foxglove.LaserScan":
        return name, codec.SCAN.encode(_scan(value, t_s))
    if schema.name == "foxglove.Grid":
        return name, codec.GRID.encode(_grid(value, t_s))
    poses = tuple(_pose2d(p, t_s) for p in value.poses)
    return name, codec.PATH.encode(Path2D(poses, t_s))


def _time_s(stamp: Any) -> float:
    return float(stamp.seconds) + float(stamp.nanos) / 1e9


def _pose2d(pose: Any, t_s: float) -> Pose2D:
    q = pose.orientation
    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
    return Pose2D(float(pose.position.x), float(pose.position.y), yaw, t_s)


def _scan(value: Any, t_s: float) -> LidarScan:
    ranges = np.asarray(value.ranges, dtype=np.float64)
    n = ranges.size
    thetas = (
        np.linspace(value.start_angle, value.end_angle, n)
        if n > 1
        else np.full(n, value.start_angle)
    )
    intensities = np.asarray(value.intensities, dtype=np.float64)
    return LidarScan(
        t=t_s,
        ranges_m=np.where(np.isfinite(ranges) & (ranges > 0), ranges, 0.0),
        thetas_rad=np.asarray(thetas, dtype=np.float64),
        times_s=np.full(n, t_s),
        intensities=intensities if intensities.size == n else np.zeros(n),
    )


def _grid(value: Any, t_s: float) -> OccupancyGrid:
    fields = {f.name: f for f in value.fields}
    width, stride, row_stride = (
        int(value.column_count),
        int(value.cell_stride),
        int(value.row_stride),
    )
    if width <= 0 or stride <= 0 or row_stride < width * stride:
        raise ValueError("grid layout")
    data = np.frombuffer(value.data, dtype=np.uint8)
    height = data.size // row_stride
    rows = data[: height * row_stride].reshape(height, row_stride)
    if "log_odds" in fields:
        offset = int(fields["log_odds"].offset)
        cells = rows[:, offset : offset + width * stride : stride].view(np.int8)
    elif "occupancy" in fields:
        offset = int(fields["occupancy"].offset)
        percent = rows[:, offset : offset + width * stride : stride].view(np.int8).astype(float)
        cells = np.where(percent < 0, 0, np.clip(np.rint(percent * 2.54 - 127), -127, 127))
    else:
        raise ValueError("grid without an occupancy or log_odds field")
    origin = value.pose.position
    return OccupancyGrid(
        np.ascontiguousarray(cells, dtype=np.int8),
        float(origin.x),
        float(origin.y),
        float(value.cell_size.x),
        t_s,
    )
