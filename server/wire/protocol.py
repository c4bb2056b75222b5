"""The `/ws` protocol, typed once: one dataclass per websocket frame, both directions.

`docs/ws-protocol.md` and `web/js/protocol.js` are generated from this module by
`python -m server.wire.gen_protocol` (`make generate`); a test fails while either is stale.

Text frames are JSON objects whose `type` says which frame it is. Every frame is a dataclass
below with a `type` field (first in the JSON, keyword-only in `__init__`) and an `Attributes:`
entry per field; frames that carry a message carry the codec's dataclass (`botlab.messages`,
`botlab.types`), and `encode` turns any of them into JSON by the one generic path,
`botlab.jsonable.to_jsonable`: enums as lower-case names, float32-faithful rounding, NaN and
infinity as null.

Map frames are binary: a tag byte (`MapTag`), a uint32 little-endian header length, the
`MapHeader` as JSON, then the zlib-compressed cells of the header's tiles, one after the other,
each row-major (row 0 = lowest y).

Client messages are JSON text frames too, parsed by `parse_client_message` into the dataclasses
of `CLIENT_MESSAGES` and handed to what the server's rooms registered for them
(`server/wire/dispatch.py`). Each command is one schema: the same dataclass is the body of its
REST route (`REST`), so a script, the websocket and the dashboard send the same JSON.
"""

from __future__ import annotations

import builtins
import dataclasses
import enum
import json
import struct
import zlib
from dataclasses import dataclass, field
from typing import Annotated, Any, ClassVar, Literal, TypeVar

import numpy as np
import numpy.typing as npt
import pydantic

from botlab import channels as ch
from botlab.channels import status_channels
from botlab.codec import FLOAT32_MAX, channel_codec
from botlab.jsonable import field_docs, summary, to_jsonable
from botlab.maptiles import POSE_LIMIT_M
from botlab.messages import MotionStatus, Path2D, PidGains, WheelTelemetry
from botlab.types import LidarScan, Pose2D
from server.model.alerts import Alert
from server.model.battery import BatteryReadout
from server.model.missions import Mission

PROTOCOL_VERSION = 6
"""Raised whenever a frame changes shape; `hello` carries it, the dashboard compares it."""

T = TypeVar("T")
PoseSource = Literal["odometry", "slam", "truth"]
POSE_SOURCES: tuple[PoseSource, ...] = ("odometry", "slam", "truth")
POSE_CHANNELS: dict[str, PoseSource] = {
    ch.MBOT_ODOMETRY: "odometry",
    ch.SLAM_POSE: "slam",
    ch.TRUE_POSE: "truth",
}
"""The channel of each pose source."""
MapLayer = Literal["map", "cspace"]
NodeState = Literal["stopped", "starting", "running", "crashed", "restarting"]
TrajectoryPoint = tuple[float, float, float, float]
"""(t s, x m, y m, theta rad)."""
TrajectoryReason = Literal["connect", "reset", "corrected"]
"""Why a `trajectory` frame came: a new client's snapshot, a reset (no points), or a correction
(the whole trajectory redrawn from SLAM's optimised poses after a loop closure)."""


def frame_type(cls: type[Any]) -> str:
    """The `type` value of a frame or message class."""
    value = next(f for f in dataclasses.fields(cls) if f.name == "type").default
    assert isinstance(value, str), f"{cls.__name__} has no `type` default"
    return value


# -- shared pieces ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Rect:
    """A rectangle of grid cells (a tile): columns x0 ... x0+w-1, rows y0 ... y0+h-1.

    Attributes:
        x0: First column.
        y0: First row (row 0 = lowest y).
        w: Columns.
        h: Rows.
    """

    x0: int
    y0: int
    w: int
    h: int

    def union(self, other: Rect) -> Rect:
        """The smallest rectangle holding both."""
        x0, y0 = min(self.x0, other.x0), min(self.y0, other.y0)
        x1 = max(self.x0 + self.w, other.x0 + other.w)
        y1 = max(self.y0 + self.h, other.y0 + other.h)
        return Rect(x0, y0, x1 - x0, y1 - y0)


@dataclass(frozen=True)
class NodeInfo:
    """One supervised worker process.

    Attributes:
        name: As in `/api/nodes/{name}`.
        state: Supervisor state.
        pid: Process id while it runs.
        restarts: Restarts after crashes so far.
        uptime_s: Time since it (re)started, s.
        last_exit_code: Exit code of its last run (negative: killed by that signal).
    """

    name: str
    state: NodeState
    pid: int | None
    restarts: int
    uptime_s: float
    last_exit_code: int | None


# -- server -> client text frames -------------------------------------------------------------


@dataclass(frozen=True)
class HelloFrame:
    """`hello`: the first frame on every connection; the whole current state follows.

    Attributes:
        type: "hello".
        version: `PROTOCOL_VERSION` of the server.
        server_time_s: The server's wall clock, s since the Unix epoch.
        channels: Every LCM channel the project knows.
    """

    type: Literal["hello"] = field(default="hello", kw_only=True)
    version: int
    server_time_s: float
    channels: list[str]


@dataclass(frozen=True)
class PoseFrame:
    """`pose`: the latest pose of one source; latest wins, at most `ws_pose_rate_hz` each.

    Attributes:
        type: "pose".
        source: Which estimate (truth is aligned to the map frame).
        pose: The pose, map frame.
    """

    type: Literal["pose"] = field(default="pose", kw_only=True)
    source: PoseSource
    pose: Pose2D


@dataclass(frozen=True)
class TrajectoryFrame:
    """`trajectory`: the kept trajectory of one source, which replaces the one drawn: on
    connect; with no points when the trajectories are reset (`set_pose`); the whole SLAM
    trajectory again when SLAM corrected it (SLAM_TRAJECTORY after a loop closure: the
    keyframes at their optimised poses, the poses between and after them moved with them).
    Latest wins per source. Its growth afterwards comes as `pose` frames.

    Attributes:
        type: "trajectory".
        source: Which estimate.
        points: (t s, x m, y m, theta rad) per kept point, oldest first.
        reason: Why it came: connect (the snapshot), reset, corrected.
    """

    type: Literal["trajectory"] = field(default="trajectory", kw_only=True)
    source: PoseSource
    points: list[TrajectoryPoint]
    reason: TrajectoryReason


@dataclass(frozen=True)
class ScanFrame:
    """`scan`: each LIDAR message (latest wins), with the pose it was taken at.

    The ranges and beam angles of the codec's `LidarScan`; its per-beam times and intensities
    are not sent (the dashboard does not draw them; they would double the frame).

    Attributes:
        type: "scan".
        t: Time of the scan, s.
        ranges_m: Range per beam, m; 0 or null: no return.
        thetas_rad: Beam angle, rad, robot frame, CCW.
        pose: The best pose (SLAM, else odometry) when it arrived, map frame; null: none yet.
    """

    type: Literal["scan"] = field(default="scan", kw_only=True)
    t: float
    ranges_m: npt.NDArray[np.float64] = field(metadata={"digits": 3})
    thetas_rad: npt.NDArray[np.float64] = field(metadata={"digits": 4})
    pose: Pose2D | None = None

    @classmethod
    def of(cls, scan: LidarScan, pose: Pose2D | None) -> ScanFrame:
        """The frame of a scan taken at `pose`."""
        return cls(t=scan.t, ranges_m=scan.ranges_m, thetas_rad=scan.thetas_rad, pose=pose)


@dataclass(frozen=True)
class PathFrame:
    """`path`: the path guidance follows (CONTROLLER_PATH), on change; empty: no path.

    Attributes:
        type: "path".
        path: The path, map frame.
    """

    type: Literal["path"] = field(default="path", kw_only=True)
    path: Path2D


@dataclass(frozen=True)
class GoalFrame:
    """`goal`: the last goal on PATH_REQUEST, whoever sent it, on change.

    Attributes:
        type: "goal".
        goal: The goal, map frame; null: none (cleared).
    """

    type: Literal["goal"] = field(default="goal", kw_only=True)
    goal: Pose2D | None


@dataclass(frozen=True)
class WheelsFrame:
    """`wheels`: every WHEEL_TELEMETRY sample since the last batch (batched at
    `ws_wheels_rate_hz`; not latest-wins).

    Attributes:
        type: "wheels".
        samples: The samples, oldest first.
    """

    type: Literal["wheels"] = field(default="wheels", kw_only=True)
    samples: list[WheelTelemetry]


@dataclass(frozen=True)
class PidFrame:
    """`pid`: the wheel gains the bot reports on PID_GAINS, on change.

    Attributes:
        type: "pid".
        gains: Both wheels' gains.
    """

    type: Literal["pid"] = field(default="pid", kw_only=True)
    gains: PidGains


@dataclass(frozen=True)
class MotionFrame:
    """`motion`: the last MOTION_STATUS, on change.

    Attributes:
        type: "motion".
        motion: The current motion command's progress.
    """

    type: Literal["motion"] = field(default="motion", kw_only=True)
    motion: MotionStatus


@dataclass(frozen=True)
class NodesFrame:
    """`nodes`: the supervised nodes, on every state change.

    Attributes:
        type: "nodes".
        nodes: Every node.
    """

    type: Literal["nodes"] = field(default="nodes", kw_only=True)
    nodes: list[NodeInfo]


@dataclass(frozen=True)
class RatesFrame:
    """`rates`: per-channel receive rates and drops, every `ws_rates_period_s`.

    Attributes:
        type: "rates".
        channels: Messages per second over the last 2 s, per subscribed LCM channel.
        dropped: Messages dropped (malformed bytes, failed handling), per channel.
        ws_dropped: Frames this client missed (replaced by newer ones, or overflowed).
    """

    type: Literal["rates"] = field(default="rates", kw_only=True)
    channels: dict[str, float]
    dropped: dict[str, int]
    ws_dropped: int


def _with_status_board(cls: type[T]) -> type[T]:
    """Give the status frame one field per status channel of the channel table
    (`botlab.channels.status_channels`), after `mission`, typed with its codec's dataclass and
    documented from its row: a status channel is declared once, there."""
    annotations = dict(cls.__annotations__)
    fields, lines = {}, []
    for channel in status_channels():
        message = channel_codec(channel.name).py_type
        fields[channel.status] = message | None
        setattr(cls, channel.status, None)
        lines.append(
            f"        {channel.status}: The last {channel.name} ({channel.direction}, "
            f"{channel.rate}); null: none yet."
        )
    keys = list(annotations)
    at = keys.index("mission") + 1
    cls.__annotations__ = {
        **{k: annotations[k] for k in keys[:at]},
        **fields,
        **{k: annotations[k] for k in keys[at:]},
    }
    cls.__doc__ = (cls.__doc__ or "").rstrip() + "\n" + "\n".join(lines) + "\n    "
    return cls


@dataclass(frozen=True)
@_with_status_board
class StatusFrame:
    """`status`: what the nodes and missions report, on change, at most `ws_status_rate_hz`.

    The ground state keeps its current status board as this frame. Besides the mission, the
    replay and the pause, it has one field per status channel of the channel table
    (`botlab/channels.py`, `status`), which holds that channel's last message.

    Attributes:
        type: "status".
        mission: The active mission, else the latest one (manual goals count only while
            guidance is paused).
        replay: The server's state is fed from a recording, not the live bus (control is off).
        paused: Why guidance is paused (the pose estimate was set): the robot holds until the
            operator resumes (`resume`) or sends a goal; "" when it is not paused.
        battery: The battery, from the last MBOT_ANALOG_IN: volts, a charge estimate and a
            level (a "low" or "critical" one is also an alert); null: no reading yet.
    """

    type: Literal["status"] = field(default="status", kw_only=True)
    mission: Mission | None = None
    replay: bool = False
    paused: str = ""
    battery: BatteryReadout | None = None

    def latest(self, channel: str, kind: builtins.type[T]) -> T | None:
        """The last message of the status channel `channel` on the board (None: none yet)."""
        value = getattr(self, STATUS_FIELDS[channel])
        assert value is None or isinstance(value, kind), f"{channel}: {type(value).__name__}"
        return value


STATUS_FIELDS: dict[str, str] = {c.name: c.status for c in status_channels()}
"""The status frame's field of each status channel."""


@dataclass(frozen=True)
class AlertsFrame:
    """`alerts`: the kept alerts (server faults, node crashes, refused goals), on change.

    Attributes:
        type: "alerts".
        alerts: Oldest first; a repeat raises `count` and moves the alert to the end.
    """

    type: Literal["alerts"] = field(default="alerts", kw_only=True)
    alerts: list[Alert]


@dataclass(frozen=True)
class RecordingFrame:
    """`recording`: the ground station's recorder (`POST /api/recordings`), every second while
    it records and on every start and stop; the same in the live and the replay view.

    Attributes:
        type: "recording".
        recording: A recording is being written.
        name: The recording being written, else the last one (null: none since start-up).
        duration_s: Time recorded, s.
        size_bytes: Bytes written so far.
        messages: Messages written so far.
        dropped: Messages the recorder could not write (its queue was full).
        stop_reason: Why the last recording stopped ("stopped", "size cap", "disk full",
            "write error"); null while recording.
        folder_bytes: Bytes of every recording in the recordings folder.
        cap_bytes: The folder's cap (`recordings_max_bytes`), bytes.
        disk_free_bytes: Free space on the folder's disk, bytes.
    """

    type: Literal["recording"] = field(default="recording", kw_only=True)
    recording: bool = False
    name: str | None = None
    duration_s: float = 0.0
    size_bytes: int = 0
    messages: int = 0
    dropped: int = 0
    stop_reason: str | None = None
    folder_bytes: int = 0
    cap_bytes: int = 0
    disk_free_bytes: int = 0


@dataclass(frozen=True)
class ReplayFrame:
    """`replay`: the dashboard's replay (`/api/replay`), on every change and about 5 times a
    second while it plays; `open` false in the live view.

    While a replay is open, every other frame but `nodes`, `alerts` and `recording` comes
    from the recording, at the replay's position, and a seek starts the client over with a
    new `hello` and that moment's whole state.

    Attributes:
        type: "replay".
        open: A recording is open for replay (control of the robot is refused).
        name: The recording.
        duration_s: Its length, s.
        t_s: The position shown, s after the recording's first message.
        playing: Playing (else paused).
        speed: Log seconds per second of playing.
        has_map: The recording holds SLAM_MAP messages.
        map_at_t: A map is shown at `t_s`: the latest SLAM_MAP at or before it, or before the
            first one that first map (false only for a recording with none).
        first_map_s: When the first SLAM_MAP came, s after the first message (None: none).
        message: What the operator should know (e.g. that the recording holds no map).
    """

    type: Literal["replay"] = field(default="replay", kw_only=True)
    open: bool = False
    name: str | None = None
    duration_s: float = 0.0
    t_s: float = 0.0
    playing: bool = False
    speed: float = 1.0
    has_map: bool = False
    map_at_t: bool = False
    first_map_s: float | None = None
    message: str | None = None


@dataclass(frozen=True)
class ErrorFrame:
    """`error`: a client message that could not be carried out; the socket stays open.

    Attributes:
        type: "error".
        message: What was wrong.
    """

    type: Literal["error"] = field(default="error", kw_only=True)
    message: str


@dataclass(frozen=True)
class PongFrame:
    """`pong`: the answer to a `ping`.

    Attributes:
        type: "pong".
        id: The ping's id.
    """

    type: Literal["pong"] = field(default="pong", kw_only=True)
    id: int | str | None


ServerFrame = (
    HelloFrame
    | PoseFrame
    | TrajectoryFrame
    | ScanFrame
    | PathFrame
    | GoalFrame
    | WheelsFrame
    | PidFrame
    | MotionFrame
    | NodesFrame
    | RatesFrame
    | StatusFrame
    | AlertsFrame
    | RecordingFrame
    | ReplayFrame
    | ErrorFrame
    | PongFrame
)
SERVER_FRAMES: tuple[type[Any], ...] = ServerFrame.__args__
"""Every server -> client text frame, in the order the docs list them."""


def encode(frame: ServerFrame) -> str:
    """A text frame: compact JSON of `to_jsonable(frame)` (NaN and infinity are null)."""
    return json.dumps(to_jsonable(frame), separators=(",", ":"), allow_nan=False)


# -- server -> client binary map frames -------------------------------------------------------


class MapTag(enum.IntEnum):
    """Byte 0 of a binary map frame: which layer it carries."""

    MAP = 1
    CSPACE = 2


MAP_HEADER_LENGTH = struct.Struct("<I")
"""Bytes 1 ... 4 of a map frame: the JSON header's length, uint32 little-endian."""


@dataclass(frozen=True)
class MapHeader:
    """The JSON header of a binary map frame (after the tag byte and the header length).

    A frame carries tiles of one grid: the whole grid (`full`), or the tiles that changed.
    Cells of tiles of an older `generation` are stale: a client drops them when it changes.

    Attributes:
        layer: "map": int8 log-odds (-127 free ... +127 occupied, 0 unknown); "cspace": uint8
            classes (0 free, 1 obstacle for the robot's centre, 2 keep-away).
        generation: Grid generation: raised when the grid's size, origin or cell size changes,
            so that cells received before are no longer in place.
        full: The tiles cover the whole grid (a late joiner's or a new generation's first).
        t: Time stamp of the grid, s.
        width: Grid columns.
        height: Grid rows.
        origin_x_m: World x of the corner of cell (0, 0), m.
        origin_y_m: World y of the corner of cell (0, 0), m.
        cell_size_m: Side of one cell, m.
        tiles: The rectangles whose cells follow, in this order.
        encoding: "zlib": the cells of all tiles, concatenated, in one zlib stream.
    """

    layer: MapLayer
    generation: int
    full: bool
    t: float
    width: int
    height: int
    origin_x_m: float
    origin_y_m: float
    cell_size_m: float
    tiles: list[Rect]
    encoding: Literal["zlib"] = "zlib"


def encode_map_frame(
    header: MapHeader, cells: npt.NDArray[np.int8] | npt.NDArray[np.uint8], level: int = 1
) -> bytes:
    """The binary frame of `header`'s tiles of `cells` ((H, W), row 0 = lowest y)."""
    tag = MapTag.MAP if header.layer == "map" else MapTag.CSPACE
    blocks = b"".join(
        np.ascontiguousarray(cells[r.y0 : r.y0 + r.h, r.x0 : r.x0 + r.w]).tobytes()
        for r in header.tiles
    )
    head = json.dumps(to_jsonable(header), separators=(",", ":"), allow_nan=False).encode()
    return bytes([tag]) + MAP_HEADER_LENGTH.pack(len(head)) + head + zlib.compress(blocks, level)


def parse_map_frame(data: bytes) -> tuple[dict[str, Any], bytes]:
    """Split a binary map frame into (JSON header with `tag` added, decompressed cells)."""
    (length,) = MAP_HEADER_LENGTH.unpack_from(data, 1)
    end = 1 + MAP_HEADER_LENGTH.size + length
    header: dict[str, Any] = json.loads(data[1 + MAP_HEADER_LENGTH.size : end].decode())
    header["tag"] = data[0]
    return header, zlib.decompress(data[end:])


# -- client -> server text frames -------------------------------------------------------------

Wire32 = Annotated[
    float, pydantic.Field(strict=True, allow_inf_nan=False, ge=-FLOAT32_MAX, le=FLOAT32_MAX)
]
"""A finite float that fits a float32 LCM field (strict: `true` is not a number)."""

THETA_LIMIT_RAD = 1000.0
"""Largest |heading| a client may send, rad (about 160 turns): 3e38 was taken, and a heading so
large has no precision left to say which way the robot faces."""
Heading = Annotated[
    float,
    pydantic.Field(strict=True, allow_inf_nan=False, ge=-THETA_LIMIT_RAD, le=THETA_LIMIT_RAD),
]
"""A heading a client sends, rad: finite, within `THETA_LIMIT_RAD`."""

PoseXY = Annotated[
    float, pydantic.Field(strict=True, allow_inf_nan=False, ge=-POSE_LIMIT_M, le=POSE_LIMIT_M)
]
"""A map coordinate of a pose estimate: within `botlab.maptiles.POSE_LIMIT_M` (50 m) of the
origin, where SLAM's map can hold it (a far one made SLAM crash on every restart)."""


def _describe(schema: dict[str, Any], cls: type[Any]) -> None:
    """The JSON schema (OpenAPI) of a message, described by its docstring."""
    schema["description"] = summary(cls)
    for name, doc in field_docs(cls).items():
        if name in schema.get("properties", {}):
            schema["properties"][name]["description"] = doc


COMMAND_CONFIG = pydantic.ConfigDict(extra="forbid", json_schema_extra=_describe)
"""A client message is one schema for the websocket and for REST: unknown fields are refused,
and the OpenAPI describes its fields as the docs do."""


@dataclass(frozen=True)
class GoalMessage:
    """`goal`: drive to a goal (a running mission is cancelled).

    Attributes:
        type: "goal".
        x: Map x, m.
        y: Map y, m.
        theta: Heading at the goal, rad, CCW; null or left out: face the goal from the robot.
    """

    __pydantic_config__ = COMMAND_CONFIG
    REST: ClassVar[str] = "POST /api/goal"
    type: Literal["goal"] = field(default="goal", kw_only=True)
    x: Wire32
    y: Wire32
    theta: Heading | None = None


@dataclass(frozen=True)
class CancelGoalMessage:
    """`cancel_goal`: stop following the goal.

    Attributes:
        type: "cancel_goal".
    """

    __pydantic_config__ = COMMAND_CONFIG
    REST: ClassVar[str] = "DELETE /api/goal"
    type: Literal["cancel_goal"] = field(default="cancel_goal", kw_only=True)


@dataclass(frozen=True)
class VelocityMessage:
    """`velocity`: teleop (within the server's limits).

    Attributes:
        type: "velocity".
        vx: Forward speed, m/s.
        wz: Turn rate, rad/s, CCW.
    """

    __pydantic_config__ = COMMAND_CONFIG
    REST: ClassVar[str] = "POST /api/velocity"
    type: Literal["velocity"] = field(default="velocity", kw_only=True)
    vx: Wire32
    wz: Wire32 = 0.0


@dataclass(frozen=True)
class StopMessage:
    """`stop`: everything stops.

    Attributes:
        type: "stop".
    """

    __pydantic_config__ = COMMAND_CONFIG
    REST: ClassVar[str] = "POST /api/stop"
    type: Literal["stop"] = field(default="stop", kw_only=True)


@dataclass(frozen=True)
class SetPoseMessage:
    """`set_pose`: the pose estimate: odometry reset there and (with `relocate_slam`) SLAM
    relocalized there on its kept map; the trajectories are cleared and guidance pauses until
    `resume` or a goal.

    Attributes:
        type: "set_pose".
        x: Map x, m, within 50 m of the origin (`botlab.maptiles.POSE_LIMIT_M`).
        y: Map y, m, within 50 m of the origin.
        theta: Heading, rad, CCW.
        relocate_slam: Also tell SLAM the robot is here (SLAM_INITIAL_POSE): it relocalizes on
            its current map, which is kept.
    """

    __pydantic_config__ = COMMAND_CONFIG
    REST: ClassVar[str] = "POST /api/pose"
    type: Literal["set_pose"] = field(default="set_pose", kw_only=True)
    x: PoseXY
    y: PoseXY
    theta: Heading
    relocate_slam: bool = True


@dataclass(frozen=True)
class ResumeMessage:
    """`resume`: guidance goes on after a pause (the pose estimate was set).

    Attributes:
        type: "resume".
    """

    __pydantic_config__ = COMMAND_CONFIG
    REST: ClassVar[str] = "POST /api/missions/resume"
    type: Literal["resume"] = field(default="resume", kw_only=True)


@dataclass(frozen=True)
class AckAlertMessage:
    """`ack_alert`: the operator has seen an alert.

    Attributes:
        type: "ack_alert".
        key: The alert's key; null or left out: every alert.
    """

    __pydantic_config__ = COMMAND_CONFIG
    REST: ClassVar[str] = "POST /api/alerts/ack"
    type: Literal["ack_alert"] = field(default="ack_alert", kw_only=True)
    key: str | None = None


@dataclass(frozen=True)
class PingMessage:
    """`ping`: answered with a `pong` carrying the same id.

    Attributes:
        type: "ping".
        id: Anything to match the answer with.
    """

    __pydantic_config__ = COMMAND_CONFIG
    REST: ClassVar[str] = ""
    type: Literal["ping"] = field(default="ping", kw_only=True)
    id: int | str | None = None


ClientMessage = (
    GoalMessage
    | CancelGoalMessage
    | VelocityMessage
    | StopMessage
    | SetPoseMessage
    | ResumeMessage
    | AckAlertMessage
    | PingMessage
)
CLIENT_MESSAGES: tuple[type[Any], ...] = ClientMessage.__args__
"""Every client -> server message."""
OPEN_MESSAGES: tuple[type[Any], ...] = (PingMessage, StopMessage)
"""Messages a client without the token may send (`stop` can only stop the robot)."""

_CLIENT_ADAPTERS = {frame_type(cls): pydantic.TypeAdapter(cls) for cls in CLIENT_MESSAGES}


class ClientMessageError(ValueError):
    """A client text frame that is not one of `CLIENT_MESSAGES` (the reason is the message)."""


def parse_client_message(text: str) -> ClientMessage:
    """The message of a client text frame (ClientMessageError saying what is wrong)."""
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ClientMessageError(f"bad JSON: {exc.msg} at position {exc.pos}") from None
    except RecursionError:
        raise ClientMessageError("bad JSON: nested too deeply") from None
    if not isinstance(raw, dict) or not isinstance(raw.get("type"), str):
        raise ClientMessageError("a message must be a JSON object with a string 'type'")
    adapter = _CLIENT_ADAPTERS.get(raw["type"])
    if adapter is None:
        raise ClientMessageError(f"unknown message type {raw['type']!r}")
    try:
        message: ClientMessage = adapter.validate_json(text, strict=True)
    except pydantic.ValidationError as exc:
        reasons = "; ".join(
            f"{'.'.join(str(p) for p in e['loc']) or 'message'}: {e['msg']}" for e in exc.errors()
        )
        raise ClientMessageError(f"{raw['type']}: {reasons}") from None
    return message
