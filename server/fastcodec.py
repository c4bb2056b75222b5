"""Fast decoders for big messages, usable as `Bus.subscribe` message types.

lcm-gen's Python decodes `occupancy_grid_t.cells` element by element (about 50 ms for an
800 x 800 map, on the LCM thread, while scans wait); `GridDecoder.decode` reads the same bytes
with one `np.frombuffer` and returns a `botlab.types.OccupancyGrid` directly. Anything that is
not a well-formed occupancy_grid_t raises ValueError (Bus drops and counts it).
"""

from __future__ import annotations

import struct

import numpy as np

from botlab.codec import us_to_s
from botlab.types import OccupancyGrid
from lcmtypes import occupancy_grid_t

_GRID_HEAD = struct.Struct(">qfffiii")


class GridDecoder:
    """`decode(bytes) -> OccupancyGrid` for occupancy_grid_t."""

    @staticmethod
    def decode(data: bytes) -> OccupancyGrid:
        fingerprint = occupancy_grid_t._get_packed_fingerprint()
        if data[:8] != fingerprint:
            raise ValueError("not an occupancy_grid_t (fingerprint differs)")
        head_end = 8 + _GRID_HEAD.size
        if len(data) < head_end:
            raise ValueError("truncated occupancy_grid_t header")
        utime, ox, oy, cell, width, height, num = _GRID_HEAD.unpack_from(data, 8)
        if width < 0 or height < 0 or width * height != num:
            raise ValueError(f"grid {width}x{height} does not hold {num} cells")
        if len(data) != head_end + num:
            raise ValueError(f"occupancy_grid_t of {num} cells has {len(data) - head_end} bytes")
        if not (np.isfinite([ox, oy, cell]).all() and cell > 0):
            raise ValueError("grid origin or cell size is not a finite positive number")
        cells = np.frombuffer(data, dtype=np.int8, count=num, offset=head_end)
        return OccupancyGrid(
            cells.reshape(height, width), float(ox), float(oy), float(cell), us_to_s(utime)
        )
