"""The typed `/ws` protocol: generated docs and JS in step, every frame documented, encoded by
the one generic path and valid against its JSON schema, client messages parsed or refused."""

from __future__ import annotations

import dataclasses
import json
import math

import jsonschema
import numpy as np
import pytest

from botlab.codes import GuidanceState, MotionKind, MotionState, PlanCode
from botlab.jsonable import field_docs, json_schema
from botlab.messages import GuidanceStatus, MotionStatus, Path2D, PidGains, WheelTelemetry
from botlab.types import Pose2D
from server.model.alerts import Alert, AlertLevel
from server.wire import gen_protocol
from server.wire.protocol import (
    CLIENT_MESSAGES,
    SERVER_FRAMES,
    AlertsFrame,
    ClientMessageError,
    ErrorFrame,
    GoalFrame,
    GoalMessage,
    HelloFrame,
    MapHeader,
    MotionFrame,
    NodeInfo,
    NodesFrame,
    PathFrame,
    PidFrame,
    PongFrame,
    PoseFrame,
    RatesFrame,
    RecordingFrame,
    Rect,
    ReplayFrame,
    ScanFrame,
    StatusFrame,
    TrajectoryFrame,
    VelocityMessage,
    WheelsFrame,
    encode,
    encode_map_frame,
    frame_type,
    parse_client_message,
    parse_map_frame,
)

POSE = Pose2D(1.25, -0.5, math.pi / 2, 1700000000.25)
SAMPLES = [
    HelloFrame(version=2, server_time_s=1700000000.5, channels=["LIDAR"]),
    PoseFrame(source="slam", pose=POSE),
    TrajectoryFrame(
        source="odometry", points=[(1.0, 0.0, 0.0, 0.0), (2.0, 0.1, 0.0, 0.05)], reason="corrected"
    ),
    ScanFrame(t=1.0, ranges_m=np.array([1.0, math.nan]), thetas_rad=np.zeros(2), pose=POSE),
    PathFrame(path=Path2D((POSE, POSE), 3.0)),
    GoalFrame(goal=None),
    WheelsFrame(samples=[WheelTelemetry(1.0, (0.2, 0.2), (0.19, 0.21), (0.3, 0.31), (0, 0))]),
    PidFrame(gains=PidGains()),
    MotionFrame(motion=MotionStatus(1.0, 3, MotionKind.TURN, MotionState.ACTIVE, 0.5, math.inf)),
    NodesFrame(nodes=[NodeInfo("slam", "running", 42, 0, 3.5, None)]),
    RatesFrame(channels={"LIDAR": 8.3}, dropped={"LIDAR": 0}, ws_dropped=2),
    StatusFrame(guidance=GuidanceStatus(GuidanceState.WAITING_POSE, POSE)),
    AlertsFrame(alerts=[Alert("node:slam", AlertLevel.ERROR, "supervisor", "crashed", 1.0, 2.0)]),
    RecordingFrame(recording=True, name="rec.lcm", duration_s=2.5, size_bytes=1024, messages=9),
    ReplayFrame(open=True, name="rec.lcm", duration_s=10.0, t_s=2.5, playing=True, speed=0.25),
    ErrorFrame(message="nope"),
    PongFrame(id=7),
]


def test_the_generated_docs_and_js_are_up_to_date() -> None:
    for path, render in gen_protocol.OUTPUTS.items():
        assert path.read_text("utf-8") == render(), (
            f"{path.name} is stale: run `make generate` (python -m server.wire.gen_protocol)"
        )


@pytest.mark.parametrize("cls", [*SERVER_FRAMES, *CLIENT_MESSAGES, MapHeader], ids=str)
def test_every_frame_field_is_documented(cls: type) -> None:
    docs = field_docs(cls)
    missing = [f.name for f in dataclasses.fields(cls) if not docs.get(f.name)]
    assert not missing, f"{cls.__name__}: no `Attributes:` entry for {missing}"


def test_every_server_frame_has_a_sample_here() -> None:
    assert [type(s) for s in SAMPLES] == list(SERVER_FRAMES)


@pytest.mark.parametrize("frame", SAMPLES, ids=lambda f: frame_type(type(f)))
def test_frames_encode_type_first_and_match_their_schema(frame: object) -> None:
    text = encode(frame)  # type: ignore[arg-type]
    assert text.startswith(f'{{"type":"{frame_type(type(frame))}"')
    jsonschema.validate(json.loads(text), json_schema(type(frame)))


def test_messages_inside_frames_are_the_codecs_dataclasses_as_json() -> None:
    status = json.loads(encode(SAMPLES[11]))
    assert status["guidance"]["state"] == "waiting_pose"  # a code as its name
    assert status["guidance"]["distance_to_goal_m"] is None  # NaN
    assert status["guidance"]["goal"] == {
        "x": 1.25,
        "y": -0.5,
        "theta": 1.570796,
        "t": 1.7e9 + 0.25,
    }
    motion = json.loads(encode(SAMPLES[8]))["motion"]
    assert (motion["kind"], motion["state"], motion["remaining"]) == ("turn", "active", None)
    scan = json.loads(encode(SAMPLES[3]))
    assert scan["ranges_m"] == [1.0, None] and scan["pose"]["x"] == 1.25


def test_a_map_frame_carries_its_tiles() -> None:
    cells = np.arange(30, dtype=np.int8).reshape(5, 6)
    tiles = [Rect(0, 0, 2, 2), Rect(3, 1, 3, 4)]
    header = MapHeader("map", 4, False, 1.0, 6, 5, -1.0, 2.0, 0.05, tiles)
    parsed, data = parse_map_frame(encode_map_frame(header, cells))
    assert parsed["tag"] == 1 and parsed["generation"] == 4
    assert parsed["tiles"] == [dataclasses.asdict(r) for r in tiles]
    assert data == cells[0:2, 0:2].tobytes() + cells[1:5, 3:6].tobytes()
    del parsed["tag"]
    jsonschema.validate(parsed, json_schema(MapHeader))


def test_client_messages_are_parsed_or_refused_with_a_reason() -> None:
    assert parse_client_message('{"type": "velocity", "vx": 1}') == VelocityMessage(vx=1.0)
    goal = parse_client_message('{"type": "goal", "x": 1, "y": 2}')
    assert goal == GoalMessage(x=1.0, y=2.0, theta=None)
    for text, reason in (
        ("{not json", "bad JSON"),
        ("[1]", "JSON object"),
        ('{"type": "teleport"}', "unknown message type 'teleport'"),
        ('{"type": "velocity", "vx": "fast"}', "velocity: vx:"),
        ('{"type": "velocity", "vx": true}', "velocity: vx:"),
        ('{"type": "goal", "x": 1}', "goal: y: Field required"),
    ):
        with pytest.raises(ClientMessageError, match=reason):
            parse_client_message(text)


def test_the_js_module_lists_every_frame_and_code() -> None:
    js = gen_protocol.render_js()
    for cls in SERVER_FRAMES:
        assert f"@typedef {{Object}} {cls.__name__}" in js
    assert 'export const PLAN_CODES = Object.freeze(/** @type {const} */ (["idle", "planned"' in js
    assert len(PlanCode) == 6 and "export const PROTOCOL_VERSION = 6;" in js
