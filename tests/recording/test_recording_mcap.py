"""MCAP export read back with the `mcap` reader and decoded with Foxglove's own schemas."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from collections import Counter
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from recording_helpers import T0_US, drive_log, grid_at, scan_at

from botlab import channels as ch
from botlab import codec, jsonable
from botlab.codec import pose_from_lcm
from botlab.messages import MapTiles
from botlab.recording.eventlog import EventLogWriter
from botlab.recording.foxglove_convert import occupancy_percent
from botlab.recording.mcap_export import export_mcap
from botlab.types import Pose2D
from lcmtypes import pose2D_t


def read_mcap(path: Path) -> tuple[Any, list[tuple[Any, Any, Any, Any]]]:
    with path.open("rb") as handle:
        reader = make_reader(handle)
        factory = DecoderFactory()
        summary = reader.get_summary()
        decoded = []
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            value: Any = None
            if channel.message_encoding == "protobuf":
                decode = factory.decoder_for(channel.message_encoding, schema)
                assert decode is not None, channel.topic
                value = decode(message.data)
            elif channel.message_encoding == "json":
                value = json.loads(message.data)
            decoded.append((schema, channel, message, value))
    return summary, decoded


def pose_of(p: Any) -> Pose2D:
    theta = 2 * math.atan2(p.orientation.z, p.orientation.w)
    return Pose2D(p.position.x, p.position.y, math.remainder(theta, math.tau))


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[Any], Any, list[Any]]:
    folder = tmp_path_factory.mktemp("mcap")
    events = drive_log(folder / "drive.lcm", seconds=3.0)
    with (folder / "drive.lcm").open("ab") as file:  # one message that does not decode
        EventLogWriter(file).write(events[-1][0] + 1, ch.LIDAR, b"\x01\x02 not a scan")
    events.append((events[-1][0] + 1, ch.LIDAR, b"\x01\x02 not a scan"))
    result = export_mcap(folder / "drive.lcm", folder / "drive.mcap")
    assert result.undecodable == {ch.LIDAR: 1} and result.events == len(events)
    summary, messages = read_mcap(folder / "drive.mcap")
    return events, summary, messages


def test_every_channel_has_a_schema_and_counts_match_the_lcm_log(exported: Any) -> None:
    events, summary, messages = exported
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert schema.name and schema.encoding, channel.topic
        if channel.message_encoding == "lcm":
            assert schema.encoding == "lcm" and b"struct" in schema.data
    counts = summary.statistics.channel_message_counts
    by_topic = {c.topic: counts[i] for i, c in summary.channels.items()}
    lcm_counts = Counter(c for _t, c, _d in events)
    assert {t[5:]: n for t, n in by_topic.items() if t.startswith("/lcm/")} == lcm_counts
    assert by_topic["/LIDAR"] == lcm_counts[ch.LIDAR] - 1  # the broken one is raw only
    for channel in (ch.SLAM_MAP, ch.SLAM_POSE, ch.MBOT_ODOMETRY, ch.TRUE_POSE, ch.SLAM_STATUS):
        assert by_topic["/" + channel] == lcm_counts[channel]
    names = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert names["/LIDAR"] == "foxglove.LaserScan" and names["/SLAM_MAP"] == "foxglove.Grid"
    assert names["/SLAM_POSE"] == names["/TRUE_POSE"] == "foxglove.PoseInFrame"
    assert names["/tf"] == "foxglove.FrameTransform"
    assert names["/SLAM_STATUS"] == "lcmtypes.slam_status_t"
    status_schema = json.loads(
        summary.schemas[
            next(c.schema_id for c in summary.channels.values() if c.topic == "/SLAM_STATUS")
        ].data
    )
    assert status_schema["type"] == "object" and "mode" in status_schema["properties"]
    assert names["/lcm/LIDAR"] == "lcmtypes.lidar_t"
    times = [m.log_time for _s, _c, m, _v in messages]
    assert all(a <= b for a, b in itertools.pairwise(times))
    assert times[0] == T0_US * 1000 and times[-1] == events[-1][0] * 1000


def test_laser_scans_and_grids_hold_the_recorded_numbers(exported: Any) -> None:
    _events, _summary, messages = exported
    scans = [(m, v) for _s, c, m, v in messages if c.topic == "/LIDAR"]
    for k, (message, scan) in enumerate(scans):
        want = scan_at(k * 0.125, k)
        assert scan.frame_id == "laser"
        assert scan.timestamp.ToNanoseconds() == message.log_time == (T0_US + k * 125_000) * 1000
        assert scan.start_angle == pytest.approx(want.thetas_rad[0], abs=1e-6)
        assert scan.end_angle == pytest.approx(want.thetas_rad[-1], abs=1e-6)
        expected = np.where(want.ranges_m > 0, want.ranges_m, np.inf)
        np.testing.assert_allclose(np.array(scan.ranges), expected, rtol=1e-6)
        np.testing.assert_allclose(np.array(scan.intensities), want.intensities, rtol=1e-6)
    grids = [v for _s, c, _m, v in messages if c.topic == "/SLAM_MAP"]
    assert len(grids) == 3
    for k, grid in enumerate(grids):
        want = grid_at(0.0, k)
        assert grid.frame_id == "map" and grid.column_count == want.width
        assert grid.cell_size.x == grid.cell_size.y == pytest.approx(0.05)
        assert (grid.pose.position.x, grid.pose.position.y) == (-1.0, -0.5)
        assert [(f.name, f.offset) for f in grid.fields] == [("occupancy", 0), ("log_odds", 1)]
        cells = np.frombuffer(grid.data, dtype=np.int8).reshape(-1, grid.column_count, 2)
        assert grid.row_stride == 2 * want.width and cells.shape[0] == want.height
        np.testing.assert_array_equal(cells[..., 1], want.cells)
        np.testing.assert_array_equal(cells[..., 0], occupancy_percent(want.cells))
    assert occupancy_percent(np.array([-127, 0, 127, 1], np.int8)).tolist() == [0, -1, 100, 50]


def test_poses_transforms_and_json_status(exported: Any) -> None:
    events, _summary, messages = exported
    odometry = [pose_from_lcm(pose2D_t.decode(d)) for _t, c, d in events if c == ch.MBOT_ODOMETRY]
    shown = [v for _s, c, _m, v in messages if c.topic == "/MBOT_ODOMETRY"]
    assert [v.frame_id for v in shown] == ["odom"] * len(odometry)
    for pose, value in zip(odometry, shown, strict=True):
        got = pose_of(value.pose)
        assert (got.x, got.y, got.theta) == pytest.approx((pose.x, pose.y, pose.theta), abs=1e-6)
    tf: dict[tuple[str, str], Pose2D] = {}
    slam: Pose2D | None = None
    slam_checked = 0
    for _s, channel, _m, value in messages:
        if channel.topic == "/SLAM_POSE":
            assert value.frame_id == "map"
            slam = pose_of(value.pose)
        if channel.topic != "/tf":
            continue
        frames = (value.parent_frame_id, value.child_frame_id)
        tf[frames] = Pose2D(
            value.translation.x,
            value.translation.y,
            2 * math.atan2(value.rotation.z, value.rotation.w),
        )
        if frames == ("map", "odom") and slam is not None:
            chained = tf[("map", "odom")].compose(tf[("odom", "base_link")])
            assert (chained.x, chained.y) == pytest.approx((slam.x, slam.y), abs=1e-5)
            slam_checked += 1
    assert slam_checked > 10
    assert tf[("base_link", "laser")] == Pose2D()
    world = tf[("map", "world")]  # truth = slam + 0.5 m in x: world sits 0.5 m behind map
    assert (world.x, world.y) == pytest.approx((-0.5, 0.0), abs=0.01)
    for schema, channel, _m, value in messages:
        if channel.message_encoding == "json":  # each JSON message fits its channel's schema
            jsonschema.validate(value, json.loads(schema.data))
    statuses = [v for _s, c, _m, v in messages if c.topic == "/SLAM_STATUS"]
    assert statuses[0] == {"mode": "full_slam", "map_path": "maze.yaml", "t": 0.0}
    velocity = [v for _s, c, _m, v in messages if c.topic == "/MBOT_VEL_CMD"]
    assert velocity[0]["vx"] == pytest.approx(0.2) and len(velocity) == 6


def test_every_status_type_has_an_object_schema_naming_its_lcm_type() -> None:
    from botlab.recording.foxglove_convert import json_schema

    for name, found in codec.REGISTRY.items():
        schema = json_schema(name)
        assert schema["type"] == "object" and schema["title"] == f"lcmtypes.{name}"
        assert set(schema["properties"]) == {
            f.name for f in dataclasses.fields(found.py_type) if f.metadata.get("json", True)
        }


SAMPLES: dict[str, Any] = {
    "map_tiles_t": MapTiles(
        generation=3,
        cleared=False,
        tile_count=5,
        origin_x_m=-1.0,
        origin_y_m=2.0,
        cell_size_m=0.05,
        tile_x=np.array([2, -4], dtype=np.int32),
        tile_y=np.array([-1, 0], dtype=np.int32),
        cells=np.arange(-4, 4, dtype=np.int8).reshape(2, 2, 2),
        t=1.5,
    )
}
"""Values for types whose all-zero default is not a valid message (no cell size)."""


def test_status_json_reads_back_to_the_same_message() -> None:
    """`jsonable.from_jsonable` undoes `to_jsonable` for every type (what `convert` relies on)."""
    checked = 0
    for name, found in codec.REGISTRY.items():
        if name == "occupancy_grid_t":
            continue  # exported as a foxglove.Grid, not JSON
        value = SAMPLES[name] if name in SAMPLES else found.from_lcm(found.lcm_type())
        text = json.dumps(jsonable.to_jsonable(value))
        assert found.encode(jsonable.from_jsonable(found.py_type, json.loads(text))) == (
            found.encode(value)
        ), name
        checked += 1
    assert checked >= 20
    with pytest.raises(ValueError, match="unknown fields"):
        jsonable.from_jsonable(codec.SLAM_STATUS.py_type, {"mode": "full_slam", "oops": 1})
    with pytest.raises(ValueError, match="mode"):
        jsonable.from_jsonable(codec.SLAM_STATUS.py_type, {"mode": "flying"})
