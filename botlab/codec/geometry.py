"""Poses, twists, paths, scans and grids (`botlab.types`, `botlab.messages.Path2D`)."""

from __future__ import annotations

import struct

import numpy as np
import numpy.typing as npt

from botlab.codec.core import US_PER_S, Codec, mirror, register, s_to_us, s_to_us_array, us_to_s
from botlab.messages import MapTiles, Path2D
from botlab.types import LidarScan, OccupancyGrid, Pose2D, Twist2D
from lcmtypes import lidar_t, map_tiles_t, occupancy_grid_t, path2D_t, pose2D_t, twist2D_t


def pose_to_lcm(pose: Pose2D) -> pose2D_t:
    msg = pose2D_t()
    msg.utime = s_to_us(pose.t)
    msg.x, msg.y, msg.theta = pose.x, pose.y, pose.theta
    return msg


def pose_from_lcm(msg: pose2D_t) -> Pose2D:
    return Pose2D(float(msg.x), float(msg.y), float(msg.theta), us_to_s(msg.utime))


def twist_to_lcm(twist: Twist2D) -> twist2D_t:
    msg = twist2D_t()
    msg.utime = s_to_us(twist.t)
    msg.vx, msg.vy, msg.wz = twist.vx, twist.vy, twist.wz
    return msg


def twist_from_lcm(msg: twist2D_t) -> Twist2D:
    return Twist2D(float(msg.vx), float(msg.wz), us_to_s(msg.utime), float(msg.vy))


def scan_to_lcm(scan: LidarScan) -> lidar_t:
    msg = lidar_t()
    n = len(scan)
    msg.utime = s_to_us(scan.t)
    msg.num_ranges = n
    msg.ranges = scan.ranges_m.astype(float).tolist()
    msg.thetas = scan.thetas_rad.astype(float).tolist()
    msg.times = s_to_us_array(scan.times_s).tolist()
    intensities = scan.intensities if len(scan.intensities) == n else np.zeros(n)
    msg.intensities = intensities.astype(float).tolist()
    return msg


def scan_from_lcm(msg: lidar_t) -> LidarScan:
    n = int(msg.num_ranges)
    return LidarScan(
        t=us_to_s(msg.utime),
        ranges_m=np.asarray(msg.ranges, dtype=np.float64).reshape(n),
        thetas_rad=np.asarray(msg.thetas, dtype=np.float64).reshape(n),
        times_s=np.asarray(msg.times, dtype=np.float64).reshape(n) / US_PER_S,
        intensities=np.asarray(msg.intensities, dtype=np.float64).reshape(n),
    )


_SCAN_HEAD = struct.Struct(">qi")
"""utime, num_ranges: the fields before the four beam arrays."""
_BEAM_BYTES = 4 + 4 + 8 + 4
"""One beam's range (float), theta (float), time (int64) and intensity (float), bytes."""


def scan_from_bytes(data: bytes) -> LidarScan:
    """`scan_from_lcm(lidar_t.decode(data))` with one `np.frombuffer` per beam array.

    lcm-gen's Python unpacks the beams into tuples that become arrays again; a scan is decoded
    by the server, SLAM and guidance, 8 times a second each.
    """
    if data[:8] != lidar_t._get_packed_fingerprint():
        raise ValueError("not a lidar_t (fingerprint differs)")
    head_end = 8 + _SCAN_HEAD.size
    if len(data) < head_end:
        raise ValueError("truncated lidar_t header")
    utime, n = _SCAN_HEAD.unpack_from(data, 8)
    if n < 0 or len(data) != head_end + n * _BEAM_BYTES:
        raise ValueError(f"lidar_t of {n} beams has {len(data) - head_end} bytes")
    arrays = []
    offset = head_end
    for dtype in (">f4", ">f4", ">i8", ">f4"):
        arrays.append(np.frombuffer(data, dtype=dtype, count=n, offset=offset).astype(np.float64))
        offset += n * np.dtype(dtype).itemsize
    ranges, thetas, times_us, intensities = arrays
    return LidarScan(
        t=us_to_s(utime),
        ranges_m=ranges,
        thetas_rad=thetas,
        times_s=times_us / US_PER_S,
        intensities=intensities,
    )


def grid_to_lcm(grid: OccupancyGrid) -> occupancy_grid_t:
    msg = occupancy_grid_t()
    msg.utime = s_to_us(grid.t)
    msg.origin_x, msg.origin_y = grid.origin_x_m, grid.origin_y_m
    msg.meters_per_cell = grid.cell_size_m
    msg.width, msg.height = grid.width, grid.height
    msg.num_cells = grid.width * grid.height
    msg.cells = np.ascontiguousarray(grid.cells, dtype=np.int8).ravel().tolist()
    return msg


def grid_from_lcm(msg: occupancy_grid_t) -> OccupancyGrid:
    width, height = int(msg.width), int(msg.height)
    _check_grid_shape(width, height, int(msg.num_cells))
    origin_x, origin_y, cell = float(msg.origin_x), float(msg.origin_y), float(msg.meters_per_cell)
    _check_grid_frame(origin_x, origin_y, cell)
    cells = np.asarray(msg.cells, dtype=np.int8).reshape(height, width)
    return OccupancyGrid(cells, origin_x, origin_y, cell, us_to_s(msg.utime))


def _check_grid_shape(width: int, height: int, num_cells: int) -> None:
    if width < 0 or height < 0 or width * height != num_cells:
        raise ValueError(f"grid {width}x{height} does not hold {num_cells} cells")


def _check_grid_frame(origin_x: float, origin_y: float, cell_size: float) -> None:
    if not (np.isfinite([origin_x, origin_y, cell_size]).all() and cell_size > 0):
        raise ValueError("grid origin or cell size is not a finite positive number")


_GRID_HEAD = struct.Struct(">qfffiii")


def grid_from_bytes(data: bytes) -> OccupancyGrid:
    """`grid_from_lcm(occupancy_grid_t.decode(data))` with one `np.frombuffer` for the cells.

    lcm-gen's Python unpacks the cells one by one (about 50 ms for an 800 × 800 map, on the LCM
    thread, while scans wait). The cells are a read-only view of `data`.
    """
    if data[:8] != occupancy_grid_t._get_packed_fingerprint():
        raise ValueError("not an occupancy_grid_t (fingerprint differs)")
    head_end = 8 + _GRID_HEAD.size
    if len(data) < head_end:
        raise ValueError("truncated occupancy_grid_t header")
    utime, ox, oy, cell, width, height, num = _GRID_HEAD.unpack_from(data, 8)
    _check_grid_shape(width, height, num)
    if len(data) != head_end + num:
        raise ValueError(f"occupancy_grid_t of {num} cells has {len(data) - head_end} bytes")
    _check_grid_frame(ox, oy, cell)
    cells = np.frombuffer(data, dtype=np.int8, count=num, offset=head_end)
    return OccupancyGrid(
        cells.reshape(height, width), float(ox), float(oy), float(cell), us_to_s(utime)
    )


def grid_to_bytes(grid: OccupancyGrid) -> bytes:
    """`grid_to_lcm(grid).encode()` with one `tobytes` for the cells (lcm-gen packs them one by
    one: about 0.3 s for a 2000 x 1500 map, in the SLAM node's loop)."""
    head = _GRID_HEAD.pack(
        s_to_us(grid.t),
        grid.origin_x_m,
        grid.origin_y_m,
        grid.cell_size_m,
        grid.width,
        grid.height,
        grid.width * grid.height,
    )
    cells = np.ascontiguousarray(grid.cells, dtype=np.int8).tobytes()
    return bytes(occupancy_grid_t._get_packed_fingerprint()) + head + cells


# -- map tiles (SLAM_MAP_TILES) ------------------------------------------------------------------

_TILES_HEAD = struct.Struct(">qqbifffii")
"""utime, generation, cleared, tile_count, origin_x, origin_y, meters_per_cell, tile_cells,
num_tiles: the fields before the tile arrays."""


def _check_tiles(tile_cells: int, num_tiles: int, num_cells: int) -> None:
    if tile_cells < 1 or num_tiles < 0 or num_cells != num_tiles * tile_cells * tile_cells:
        raise ValueError(
            f"map tiles: {num_cells} cells do not make {num_tiles} tiles of {tile_cells}^2"
        )


def tiles_to_lcm(tiles: MapTiles) -> map_tiles_t:
    msg = map_tiles_t()
    msg.utime = s_to_us(tiles.t)
    msg.generation, msg.cleared, msg.tile_count = tiles.generation, tiles.cleared, tiles.tile_count
    msg.origin_x, msg.origin_y = tiles.origin_x_m, tiles.origin_y_m
    msg.meters_per_cell, msg.tile_cells = tiles.cell_size_m, tiles.tile_cells
    msg.num_tiles = len(tiles)
    msg.tile_x = tiles.tile_x.astype(int).tolist()
    msg.tile_y = tiles.tile_y.astype(int).tolist()
    msg.num_cells = int(tiles.cells.size)
    msg.cells = np.ascontiguousarray(tiles.cells, dtype=np.int8).ravel().tolist()
    return msg


def _tiles(
    head: tuple[int, int, int, int, float, float, float, int, int],
    tile_x: npt.NDArray[np.int32],
    tile_y: npt.NDArray[np.int32],
    cells: npt.NDArray[np.int8],
) -> MapTiles:
    utime, generation, cleared, tile_count, ox, oy, cell, tile_cells, num_tiles = head
    _check_grid_frame(ox, oy, cell)
    return MapTiles(
        generation=int(generation),
        cleared=bool(cleared),
        tile_count=int(tile_count),
        origin_x_m=float(ox),
        origin_y_m=float(oy),
        cell_size_m=float(cell),
        tile_x=tile_x,
        tile_y=tile_y,
        cells=cells.reshape(num_tiles, tile_cells, tile_cells),
        t=us_to_s(utime),
    )


def tiles_from_lcm(msg: map_tiles_t) -> MapTiles:
    n, side = int(msg.num_tiles), int(msg.tile_cells)
    _check_tiles(side, n, int(msg.num_cells))
    head = (msg.utime, msg.generation, msg.cleared, msg.tile_count, msg.origin_x, msg.origin_y)
    return _tiles(
        (*head, msg.meters_per_cell, side, n),
        np.asarray(msg.tile_x, dtype=np.int32).reshape(n),
        np.asarray(msg.tile_y, dtype=np.int32).reshape(n),
        np.asarray(msg.cells, dtype=np.int8),
    )


def tiles_from_bytes(data: bytes) -> MapTiles:
    """`tiles_from_lcm(map_tiles_t.decode(data))` with `np.frombuffer` for the arrays (the cells
    are a read-only view of `data`)."""
    if data[:8] != map_tiles_t._get_packed_fingerprint():
        raise ValueError("not a map_tiles_t (fingerprint differs)")
    at = 8 + _TILES_HEAD.size
    if len(data) < at:
        raise ValueError("truncated map_tiles_t header")
    head = _TILES_HEAD.unpack_from(data, 8)
    side, n = head[7], head[8]
    if n < 0 or len(data) < at + 8 * n + 4:
        raise ValueError(f"map_tiles_t of {n} tiles is truncated")
    tile_x = np.frombuffer(data, dtype=">i4", count=n, offset=at).astype(np.int32)
    tile_y = np.frombuffer(data, dtype=">i4", count=n, offset=at + 4 * n).astype(np.int32)
    (num_cells,) = struct.unpack_from(">i", data, at + 8 * n)
    _check_tiles(side, n, num_cells)
    start = at + 8 * n + 4
    if len(data) != start + num_cells:
        raise ValueError(f"map_tiles_t of {num_cells} cells has {len(data) - start} bytes")
    cells = np.frombuffer(data, dtype=np.int8, count=num_cells, offset=start)
    return _tiles(head, tile_x, tile_y, cells)


def tiles_to_bytes(tiles: MapTiles) -> bytes:
    """`tiles_to_lcm(tiles).encode()` with `tobytes` for the arrays."""
    n, side = len(tiles), tiles.tile_cells
    head = _TILES_HEAD.pack(
        s_to_us(tiles.t),
        tiles.generation,
        tiles.cleared,
        tiles.tile_count,
        tiles.origin_x_m,
        tiles.origin_y_m,
        tiles.cell_size_m,
        side,
        n,
    )
    return b"".join(
        (
            bytes(map_tiles_t._get_packed_fingerprint()),
            head,
            np.ascontiguousarray(tiles.tile_x, dtype=">i4").tobytes(),
            np.ascontiguousarray(tiles.tile_y, dtype=">i4").tobytes(),
            struct.pack(">i", n * side * side),
            np.ascontiguousarray(tiles.cells, dtype=np.int8).tobytes(),
        )
    )


POSE = register(Codec(pose2D_t, Pose2D, pose_to_lcm, pose_from_lcm))
TWIST = register(Codec(twist2D_t, Twist2D, twist_to_lcm, twist_from_lcm))
SCAN = register(Codec(lidar_t, LidarScan, scan_to_lcm, scan_from_lcm, fast_decode=scan_from_bytes))
PATH = mirror(path2D_t, Path2D, renames={"poses": "path"})
GRID = register(
    Codec(
        occupancy_grid_t,
        OccupancyGrid,
        grid_to_lcm,
        grid_from_lcm,
        fast_decode=grid_from_bytes,
        fast_encode=grid_to_bytes,
    )
)
MAP_TILES = register(
    Codec(
        map_tiles_t,
        MapTiles,
        tiles_to_lcm,
        tiles_from_lcm,
        fast_decode=tiles_from_bytes,
        fast_encode=tiles_to_bytes,
    )
)
