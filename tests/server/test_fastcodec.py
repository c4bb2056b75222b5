"""The fast occupancy-grid decoder agrees with lcm-gen's and refuses malformed bytes."""

from __future__ import annotations

import numpy as np
import pytest

from botlab.codec import grid_from_lcm, grid_to_lcm
from botlab.types import OccupancyGrid
from lcmtypes import pose2D_t
from server.fastcodec import GridDecoder


def test_same_grid_as_the_generated_decoder() -> None:
    cells = np.random.default_rng(1).integers(-127, 128, (37, 51)).astype(np.int8)
    data = grid_to_lcm(OccupancyGrid(cells, -1.25, 2.5, 0.05, 12.5)).encode()
    fast = GridDecoder.decode(data)
    ref = grid_from_lcm(type(grid_to_lcm(OccupancyGrid(cells, 0, 0, 1))).decode(data))
    np.testing.assert_array_equal(fast.cells, ref.cells)
    assert (fast.origin_x_m, fast.origin_y_m, fast.cell_size_m, fast.t) == (
        ref.origin_x_m,
        ref.origin_y_m,
        ref.cell_size_m,
        ref.t,
    )
    assert fast.cells.shape == (37, 51)


def test_malformed_bytes_raise() -> None:
    good = grid_to_lcm(OccupancyGrid(np.zeros((4, 5), np.int8), 0, 0, 0.1)).encode()
    for bad in (good[:-1], good + b"\0", good[:20], pose2D_t().encode(), b""):
        with pytest.raises(ValueError):
            GridDecoder.decode(bad)
    liar = bytearray(good)
    liar[8 + 8 + 12 : 8 + 8 + 16] = (9).to_bytes(4, "big")  # width 9 with 20 cells
    with pytest.raises(ValueError, match="does not hold"):
        GridDecoder.decode(bytes(liar))
