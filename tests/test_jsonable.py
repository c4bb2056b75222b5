"""The one dataclass → JSON path and its schema: every message validates against its schema."""

from __future__ import annotations

import dataclasses
import inspect
import json
import math

import jsonschema
import numpy as np
import pytest

from botlab import codec, messages, types
from botlab.codes import GuidanceState
from botlab.jsonable import field_docs, json_schema, round_float, to_jsonable
from botlab.messages import GuidanceStatus
from botlab.types import LidarScan, Pose2D

MESSAGE_CLASSES = sorted(
    {c.py_type for c in codec.REGISTRY.values()}
    | {
        cls
        for module in (messages, types)
        for _name, cls in inspect.getmembers(module, inspect.isclass)
        if dataclasses.is_dataclass(cls) and cls.__module__ == module.__name__
    },
    key=lambda cls: cls.__name__,
)


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=lambda c: c.__name__)
def test_every_field_is_documented(cls: type) -> None:
    docs = field_docs(cls)
    missing = [f.name for f in dataclasses.fields(cls) if not docs.get(f.name)]
    assert not missing, f"{cls.__name__}: no `Attributes:` entry for {missing}"


def test_rules() -> None:
    status = GuidanceStatus(
        GuidanceState.WAITING_POSE, Pose2D(0.30000001192092896, -2.0, math.inf, 1700000058.0612345)
    )
    out = to_jsonable(status)
    assert out["state"] == "waiting_pose"
    assert out["distance_to_goal_m"] is None  # NaN
    assert out["goal"] == {"x": 0.3, "y": -2.0, "theta": None, "t": 1700000058.061234}
    assert round_float(1.2345678e-5) == 1.234568e-5
    json.dumps(out, allow_nan=False)


def test_arrays_round_and_null_non_finite() -> None:
    scan = LidarScan(1.5, np.array([1.23456789, np.nan]), np.zeros(2), np.array([1.5, 1.5]))
    out = to_jsonable(scan)
    assert out["ranges_m"] == [1.234568, None]
    assert out["intensities"] == []


@pytest.mark.parametrize("lcm_type", sorted(codec.REGISTRY))
def test_messages_validate_against_their_schema(lcm_type: str) -> None:
    c = codec.codec_for(lcm_type)
    msg = c.lcm_type()
    if lcm_type == "occupancy_grid_t":  # a grid needs cells of a size
        msg.width, msg.height, msg.num_cells, msg.cells = 2, 1, 2, [-127, 127]
        msg.meters_per_cell = 0.05
    if lcm_type == "map_tiles_t":  # tiles need cells of a size, filling them
        msg.tile_cells, msg.num_tiles, msg.tile_x, msg.tile_y = 1, 2, [0, -3], [5, 0]
        msg.num_cells, msg.cells, msg.meters_per_cell = 2, [-127, 127], 0.05
    value = c.decode(msg.encode())
    schema = json_schema(c.py_type)
    jsonschema.validate(to_jsonable(value), schema)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**to_jsonable(value), "unexpected": 1}, schema)
