"""One codec per LCM type, round-trip tested over every definition in `lcmtypes/defs/`.

The messages are generated from lcm-gen's own description of each type (`__slots__`,
`__typenames__`, `__dimensions__`), so a new `.lcm` is covered without a new test, and one
without a codec fails here.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import lcmtypes
from botlab import codec
from botlab.bus import Bus
from botlab.channels import CHANNELS, SLAM_POSE
from botlab.codes import GuidanceState, MotionKind, PlanCode
from botlab.gen_codes import ENUMS
from botlab.messages import GuidanceStatus, MotionCommand
from botlab.types import Pose2D, wrap_angle

ROOT = Path(__file__).resolve().parents[1]
DEF_NAMES = sorted(p.stem for p in (ROOT / "lcmtypes" / "defs").glob("*.lcm"))
ENUM_OF_FIELD = {field: spec for spec in ENUMS for field in spec.fields}
UTIME_US = st.integers(-(10**15), 4 * 10**15)  # 1938 ... 2096: whole µs survive float64 seconds
MICROSECOND_FIELDS = {"utime", "times"}  # int64 µs stamps, seconds in the dataclasses
INT_RANGES = {"int8_t": 7, "int16_t": 15, "int32_t": 31, "int64_t": 63}


def _enum_values(lcm_type: str, field: str) -> list[int]:
    spec = ENUM_OF_FIELD[f"{lcm_type}.{field}"]
    cls = getattr(lcmtypes, spec.lcm_type)
    names = [n for n in dir(cls) if n.isupper() and n.startswith(spec.prefix)]
    return sorted({int(getattr(cls, n)) for n in names})


def _scalar(
    lcm_type: str, field: str, typename: str, utime: st.SearchStrategy[int]
) -> st.SearchStrategy[Any]:
    if f"{lcm_type}.{field}" in ENUM_OF_FIELD:
        return st.sampled_from(_enum_values(lcm_type, field))
    if field in MICROSECOND_FIELDS:
        return utime
    if typename in INT_RANGES:
        bits = INT_RANGES[typename]
        return st.integers(-(2**bits), 2**bits - 1)
    if typename == "float":
        return st.floats(width=32, allow_nan=False, allow_infinity=False)
    if typename == "double":
        return st.floats(allow_nan=False, allow_infinity=False)
    if typename == "boolean":
        return st.booleans()
    if typename == "string":
        return st.text(st.characters(blacklist_characters="\x00", codec="utf-8"), max_size=12)
    if typename.startswith("lcmtypes."):
        return message(typename.removeprefix("lcmtypes."), utime)
    raise AssertionError(f"no strategy for {typename}")


@st.composite
def message(draw: st.DrawFn, lcm_type: str, utime: st.SearchStrategy[int] = UTIME_US) -> Any:
    """A random well-formed message of `lcm_type` (counts match their arrays)."""
    cls = getattr(lcmtypes, lcm_type)
    msg = cls()
    counts: dict[str, int] = {}
    for _field, _typename, dims in fields_of(cls):
        for dim in dims or ():
            if isinstance(dim, str) and dim not in counts:
                counts[dim] = draw(st.integers(0, 4))
    for field, typename, dims in fields_of(cls):
        if field in counts:
            setattr(msg, field, counts[field])
        elif dims is None:
            setattr(msg, field, draw(_scalar(lcm_type, field, typename, utime)))
        else:
            (dim,) = dims
            n = counts[dim] if isinstance(dim, str) else int(dim)
            setattr(msg, field, [draw(_scalar(lcm_type, field, typename, utime)) for _ in range(n)])
    return FIXUPS.get(lcm_type, lambda m, _d: m)(msg, draw)


def fields_of(cls: Any) -> list[tuple[str, str, Any]]:
    return list(zip(cls.__slots__, cls.__typenames__, cls.__dimensions__, strict=True))


def _valid_grid(msg: Any, draw: st.DrawFn) -> Any:
    """A grid's cells must fill width × height, and its cells must have a size."""
    msg.width, msg.height = draw(st.integers(0, 6)), draw(st.integers(0, 6))
    msg.num_cells = msg.width * msg.height
    msg.cells = draw(st.lists(st.integers(-128, 127), min_size=msg.num_cells,
                              max_size=msg.num_cells))  # fmt: skip
    msg.meters_per_cell = draw(st.floats(0.0009765625, 8.0, width=32))
    return msg


def _valid_tiles(msg: Any, draw: st.DrawFn) -> Any:
    """Tiles: both coordinate arrays one per tile, their cells filling them."""
    msg.tile_cells, msg.num_tiles = draw(st.integers(1, 3)), draw(st.integers(0, 3))
    msg.tile_x = draw(st.lists(st.integers(-(2**31), 2**31 - 1), min_size=msg.num_tiles,
                               max_size=msg.num_tiles))  # fmt: skip
    msg.tile_y = list(reversed(msg.tile_x))
    msg.num_cells = msg.num_tiles * msg.tile_cells**2
    msg.cells = draw(st.lists(st.integers(-128, 127), min_size=msg.num_cells,
                              max_size=msg.num_cells))  # fmt: skip
    msg.meters_per_cell = draw(st.floats(0.0009765625, 8.0, width=32))
    return msg


FIXUPS = {"occupancy_grid_t": _valid_grid, "map_tiles_t": _valid_tiles}


def _zero_unused(msg: Any, unused: tuple[str, ...]) -> Any:
    for item in unused:
        field, index = re.fullmatch(r"(\w+)\[(\d+)\]", item).groups()  # type: ignore[union-attr]
        getattr(msg, field)[int(index)] = 0
    return msg


def test_every_definition_has_one_codec() -> None:
    assert sorted(codec.REGISTRY) == DEF_NAMES
    for name, c in codec.REGISTRY.items():
        assert c.lcm_type is getattr(lcmtypes, name)


@pytest.mark.parametrize("lcm_type", DEF_NAMES)
def test_round_trip_is_byte_identical(lcm_type: str) -> None:
    c = codec.codec_for(lcm_type)

    @settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(message(lcm_type))
    def check(msg: Any) -> None:
        wire = _zero_unused(msg, c.unused).encode()
        value = c.decode(wire)
        assert isinstance(value, c.py_type)
        assert c.encode(value) == wire
        assert c.encode(c.from_lcm(c.lcm_type.decode(wire))) == wire  # the slow path too

    check()


ANY_INT64 = st.one_of(
    st.sampled_from([-(2**63), -(2**63) + 1, 2**63 - 513, 2**63 - 1]),
    st.integers(-(2**63), 2**63 - 1),
)


@pytest.mark.parametrize("lcm_type", DEF_NAMES)
def test_any_int64_stamp_is_sent_back_saturated_not_raised(lcm_type: str) -> None:
    """A node answering a message stamped at int64's far end (seconds in between) can send."""
    c = codec.codec_for(lcm_type)

    @settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(message(lcm_type, ANY_INT64))
    def check(msg: Any) -> None:
        wire = _zero_unused(msg, c.unused).encode()
        again = c.lcm_type.decode(c.encode(c.decode(wire)))
        if hasattr(msg, "utime"):
            assert abs(again.utime - msg.utime) <= 2**63 * 2**-52  # float64 seconds' resolution

    check()


@pytest.mark.parametrize("lcm_type", DEF_NAMES)
def test_unused_slots_are_sent_as_zero(lcm_type: str) -> None:
    c = codec.codec_for(lcm_type)
    for item in c.unused:
        field, index = re.fullmatch(r"(\w+)\[(\d+)\]", item).groups()  # type: ignore[union-attr]
        msg = c.lcm_type()
        getattr(msg, field)[int(index)] = 5
        assert getattr(c.to_lcm(c.decode(msg.encode())), field)[int(index)] == 0


def test_channel_table_names_registered_types() -> None:
    for channel in CHANNELS:
        assert codec.channel_codec(channel.name).type_name == channel.type_name


def test_unknown_codes_and_bad_grids_are_refused() -> None:
    status = codec.GUIDANCE_STATUS.to_lcm(GuidanceStatus(GuidanceState.REACHED, Pose2D()))
    status.state = 42
    with pytest.raises(ValueError):
        codec.GUIDANCE_STATUS.decode(status.encode())
    grid = lcmtypes.occupancy_grid_t()
    grid.width, grid.height, grid.num_cells, grid.cells = 2, 2, 3, [0, 0, 0]
    with pytest.raises(ValueError):
        codec.GRID.decode(grid.encode())
    grid.num_cells, grid.cells, grid.meters_per_cell = 4, [0] * 4, 0.0
    with pytest.raises(ValueError):
        codec.GRID.decode(grid.encode())
    grid.meters_per_cell, grid.origin_x = 0.05, math.nan
    with pytest.raises(ValueError):
        codec.grid_from_lcm(lcmtypes.occupancy_grid_t.decode(grid.encode()))


def test_nan_survives_a_round_trip() -> None:
    status = GuidanceStatus(GuidanceState.IDLE, Pose2D(), distance_to_goal_m=math.nan)
    back = codec.GUIDANCE_STATUS.decode(codec.GUIDANCE_STATUS.encode(status))
    assert math.isnan(back.distance_to_goal_m) and back.state is GuidanceState.IDLE


def test_grid_fast_path_equals_the_lcm_gen_path() -> None:
    cells = np.random.default_rng(1).integers(-127, 128, size=(30, 40)).astype(np.int8)
    grid = codec.GRID.from_lcm(lcmtypes.occupancy_grid_t.decode(
        codec.grid_to_lcm(codec.GRID.decode(_grid_bytes(cells))).encode()))  # fmt: skip
    np.testing.assert_array_equal(grid.cells, cells)
    assert (grid.width, grid.height, grid.origin_x_m) == (40, 30, -1.5)


def _grid_bytes(cells: np.ndarray[Any, Any]) -> bytes:
    msg = lcmtypes.occupancy_grid_t()
    msg.origin_x, msg.origin_y, msg.meters_per_cell = -1.5, -2.0, 0.05
    msg.height, msg.width = cells.shape
    msg.num_cells = cells.size
    msg.cells = cells.ravel().tolist()
    data: bytes = msg.encode()
    return data


def test_motion_command_amount_is_in_its_kinds_field() -> None:
    fwd = codec.MOTION_CMD.to_lcm(
        MotionCommand.of(MotionKind.FORWARD, -0.5, speed=0.2, id=7, t=2.0)
    )
    assert (fwd.id, fwd.distance_m, fwd.angle_rad, fwd.utime) == (7, -0.5, 0.0, 2_000_000)
    turn = MotionCommand.of(MotionKind.TURN, 1.5, tolerance=0.01)
    assert (turn.amount, codec.MOTION_CMD.to_lcm(turn).distance_m) == (1.5, 0.0)


def test_codes_are_the_lcm_constants() -> None:
    assert int(PlanCode.NO_MAP) == lcmtypes.planner_status_t.NO_MAP
    assert int(GuidanceState.WAITING_POSE) == lcmtypes.guidance_status_t.WAITING_POSE


def test_bus_refuses_a_codec_of_another_type(lcm_url: str) -> None:
    bus = Bus(lcm_url)
    with pytest.raises(TypeError):
        bus.subscribe(SLAM_POSE, codec.TWIST, lambda _t: None)
    with pytest.raises(TypeError):
        bus.send(SLAM_POSE, codec.GRID, None)  # type: ignore[arg-type]


def test_pose_algebra() -> None:
    a = Pose2D(1.0, 2.0, 0.5)
    b = Pose2D(-0.3, 0.7, -2.0)
    rel = b.relative_to(a)
    again = a.compose(rel)
    assert math.isclose(again.x, b.x, abs_tol=1e-12)
    assert math.isclose(again.y, b.y, abs_tol=1e-12)
    assert math.isclose(wrap_angle(again.theta - b.theta), 0.0, abs_tol=1e-12)
    assert wrap_angle(math.pi) == math.pi and wrap_angle(-math.pi) == math.pi


@pytest.mark.parametrize("lcm_type", DEF_NAMES)
def test_truncated_or_foreign_bytes_raise(lcm_type: str) -> None:
    c = codec.codec_for(lcm_type)
    other = "pose2D_t" if lcm_type != "pose2D_t" else "twist2D_t"
    good = c.lcm_type().encode()
    for bad in (good[:-1], b"", codec.codec_for(other).lcm_type().encode()):
        with pytest.raises(Exception):  # noqa: B017 - ValueError or struct.error: Bus counts both
            c.decode(bad)


def test_grid_fast_path_refuses_a_lying_size() -> None:
    good = _grid_bytes(np.zeros((4, 5), np.int8))
    for bad in (good[:-1], good + b"\0", good[:20]):
        with pytest.raises(ValueError):
            codec.GRID.decode(bad)
    liar = bytearray(good)
    liar[8 + 8 + 12 : 8 + 8 + 16] = (9).to_bytes(4, "big")  # width 9 with 20 cells
    with pytest.raises(ValueError, match="does not hold"):
        codec.GRID.decode(bytes(liar))


def test_a_mirror_must_cover_every_wire_field() -> None:
    @dataclasses.dataclass(frozen=True)
    class Partial:
        """A status without its message.

        Attributes:
            state: The state.
            t: Time, s.
        """

        state: GuidanceState
        t: float = 0.0

    with pytest.raises(TypeError, match="no field for"):
        codec.mirror(lcmtypes.guidance_status_t, Partial)
    assert "guidance_status_t" in codec.REGISTRY and codec.REGISTRY[
        "guidance_status_t"
    ].py_type is (GuidanceStatus)


def _scan_message(n: int) -> lcmtypes.lidar_t:
    rng = np.random.default_rng(n)
    msg = lcmtypes.lidar_t()
    msg.utime, msg.num_ranges = 1_234_567_890_123, n
    msg.ranges = rng.uniform(0.0, 12.0, n).tolist()
    msg.thetas = rng.uniform(-np.pi, np.pi, n).tolist()
    msg.times = rng.integers(-(2**62), 2**62, n).tolist()
    msg.intensities = [float("nan"), *rng.uniform(0.0, 50.0, n - 1)] if n else []
    return msg


@pytest.mark.parametrize("n", [0, 1, 361])
def test_scan_fast_path_equals_the_lcm_gen_path(n: int) -> None:
    data = _scan_message(n).encode()
    fast, slow = codec.SCAN.decode(data), codec.scan_from_lcm(lcmtypes.lidar_t.decode(data))
    assert fast.t == slow.t
    for name in ("ranges_m", "thetas_rad", "times_s", "intensities"):
        a, b = getattr(fast, name), getattr(slow, name)
        assert a.dtype == b.dtype == np.float64 and a.flags.writeable
        np.testing.assert_array_equal(a, b)


def test_scan_fast_path_refuses_a_lying_count() -> None:
    good = _scan_message(5).encode()
    for bad in (good[:-1], good + b"\0", good[:15], b""):
        with pytest.raises(ValueError):
            codec.SCAN.decode(bad)
    for count in (6, 4, -1):
        liar = bytearray(good)
        liar[16:20] = count.to_bytes(4, "big", signed=True)
        with pytest.raises(ValueError, match="beams"):
            codec.SCAN.decode(bytes(liar))


@pytest.mark.parametrize(
    "lcm_type", [n for n in DEF_NAMES if codec.codec_for(n).fast_decode is None]
)
def test_one_byte_more_or_less_is_refused(lcm_type: str) -> None:
    """Every way `Codec.decode` frames an lcm-gen message (fixed size, the bytes read,
    re-encoding) refuses trailing bytes and a last field cut short (the fast paths: above)."""
    c = codec.codec_for(lcm_type)
    good = c.lcm_type().encode()
    c.decode(good)
    for bad in (good + b"\0", good[:-1]):
        with pytest.raises(Exception):  # noqa: B017 - ValueError or struct.error: Bus counts both
            c.decode(bad)


def test_a_string_cut_short_is_refused() -> None:
    """lcm-gen reads a string past the end of the bytes as a shorter one: still refused."""
    status = GuidanceStatus(GuidanceState.IDLE, Pose2D(), message="following the path")
    data = codec.GUIDANCE_STATUS.encode(status)
    for cut in (1, 3, len(status.message) + 1):
        with pytest.raises(ValueError, match="bytes wanted"):
            codec.GUIDANCE_STATUS.decode(data[:-cut])
