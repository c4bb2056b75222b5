"""Issue 19's fuzz: SLAM_MAP_TILES messages that decode (hostile field values, not bytes) against
a held map, and JSON strings with lone surrogates on every REST route that takes a body.

`make test` runs 25 examples each (seed 20); `bench/fuzz.py` runs thousands (targets
`map-tiles` and `surrogates`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from botlab.maptiles import TileMosaic
from botlab.messages import MapTiles

EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", "25"))
SEED = int(os.environ.get("FUZZ_SEED", "20"))
INT32 = st.integers(-(2**31), 2**31 - 1)
HOSTILE_INTS = st.sampled_from([0, 1, -1, 2**31 - 1, -(2**31), 2**30, 1 << 16]) | INT32
HOSTILE_FLOATS = st.sampled_from([0.0, -0.0, 1e-30, 3.4e38, -3.4e38, float("nan"), float("inf")])


def held_map() -> TileMosaic:
    mosaic = TileMosaic()
    keys = [(x, y) for x in range(-2, 3) for y in range(-2, 2)]
    cells = np.full((len(keys), 32, 32), -100, dtype=np.int8)
    cells[:, :, 0] = 120
    mosaic.apply_tiles(
        MapTiles(
            5,
            True,
            len(keys),
            0.0,
            0.0,
            0.025,
            np.array([k[0] for k in keys], dtype=np.int32),
            np.array([k[1] for k in keys], dtype=np.int32),
            cells,
            1.0,
        )
    )
    return mosaic


@st.composite
def hostile_tiles(draw: st.DrawFn) -> MapTiles:
    n = draw(st.integers(0, 3))
    side = draw(st.sampled_from([1, 2, 8, 32]))
    same_frame = draw(st.booleans())
    return MapTiles(
        generation=draw(HOSTILE_INTS),
        cleared=False,
        # a new generation that says the map has fewer tiles than held still drops the rest once
        # complete (a re-render is told apart from it by nothing in the message): left open
        tile_count=draw(st.integers(20, 2**31 - 1)),
        origin_x_m=0.0 if same_frame else draw(HOSTILE_FLOATS | st.floats(-1e6, 1e6)),
        origin_y_m=0.0 if same_frame else draw(HOSTILE_FLOATS),
        cell_size_m=0.025 if same_frame else draw(HOSTILE_FLOATS | st.floats(1e-6, 10.0)),
        tile_x=np.array([draw(HOSTILE_INTS) for _ in range(n)], dtype=np.int32),
        tile_y=np.array([draw(HOSTILE_INTS) for _ in range(n)], dtype=np.int32),
        cells=np.full((n, side, side), 50, dtype=np.int8),
        t=draw(HOSTILE_FLOATS),
    )


@seed(SEED)
@settings(max_examples=EXAMPLES, deadline=None, database=None)
@given(message=hostile_tiles())
def test_fuzz_map_tiles_a_refused_message_leaves_the_map_held(message: MapTiles) -> None:
    """One message alone, not starting a new map: taken, or refused with the map unchanged; it
    never raises anything else and never makes the map lose its known cells."""
    mosaic = held_map()
    known = int(np.count_nonzero(mosaic.cells))
    before = mosaic.cells.copy()
    try:
        mosaic.apply_tiles(message)
    except ValueError:
        assert np.array_equal(mosaic.cells, before)
        return
    assert mosaic.cells.size <= mosaic.max_cells
    assert int(np.count_nonzero(mosaic.cells)) >= known - 3 * 32 * 32  # at most its tiles


LONE = st.sampled_from(["\ud800", "\udfff", "a\udc80b", "\ud83d"])
"""Lone surrogates (a JSON `\\uD800` escape reads as one; UTF-8 cannot encode it)."""
BODY_ROUTES = [
    "/api/goal",
    "/api/pose",
    "/api/velocity",
    "/api/missions",
    "/api/maps",
    "/api/recordings",
    "/api/replay",
    "/api/slam-runs",
    "/api/presets",
    "/api/alerts/ack",
    "/api/motion",
    "/api/calibration",
    "/api/pid",
]

json_value = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=False) | st.integers() | LONE | st.text(),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(LONE | st.text(), inner, max_size=3)
    ),
    max_leaves=8,
)


@pytest.fixture(scope="module")
def surrogate_client(tmp_path_factory: pytest.TempPathFactory) -> Any:
    from server_helpers import TEST_TOKEN, authorized_client

    from server.app import create_app
    from server.core.config import Settings

    tmp: Path = tmp_path_factory.mktemp("surrogates")
    app = create_app(
        Settings(lcm_url="memq://", nodes=[], viser_enabled=False, token=TEST_TOKEN, data_dir=tmp)
    )
    with authorized_client(app) as client:
        yield client


def test_fuzz_lone_surrogates_on_every_route_never_500(surrogate_client: Any) -> None:
    @seed(SEED)
    @settings(
        max_examples=EXAMPLES,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    )
    @given(
        route=st.sampled_from(BODY_ROUTES),
        body=st.dictionaries(
            st.sampled_from(["x", "y", "name", "recording", "params", "key"]) | LONE,
            json_value,
            max_size=4,
        ),
    )
    def fuzz(route: str, body: dict[str, Any]) -> None:
        text = json.dumps(body)  # ensure_ascii: a lone surrogate goes as a \\uD800 escape
        answer = surrogate_client.post(
            route, content=text.encode(), headers={"content-type": "application/json"}
        )
        assert answer.status_code < 500, (route, text, answer.status_code, answer.text)
        answer.content.decode("utf-8")
        surrogate_client.post("/api/stop")
        surrogate_client.delete("/api/replay")

    fuzz()
