"""The SLAM map: metadata, PNG, and the ROS map_server pair (PGM + YAML, loadable by Nav2)."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml
from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import PlainTextResponse, Response
from PIL import Image

from botlab.types import OccupancyGrid
from server.api.deps import RuntimeDep, StateDep
from server.api.models import MapPublic
from server.core.security import ERROR_BODY

router = APIRouter(tags=["map"])

NO_MAP: dict[int | str, dict[str, Any]] = {
    404: {"description": "no map yet (nothing on SLAM_MAP)", **ERROR_BODY}
}

PGM_OCCUPIED, PGM_FREE, PGM_UNKNOWN = 0, 254, 205
PNG_MARGIN_CELLS = 4
"""Unknown cells kept around the known area in map.png."""


def _grid(state: StateDep) -> OccupancyGrid:
    grid = state.occupancy_grid()
    if grid is None:
        raise HTTPException(
            404, "no map yet: nothing has been received on SLAM_MAP or SLAM_MAP_TILES"
        )
    return grid


def pgm_pixels(grid: OccupancyGrid, occupied: int, free: int) -> npt.NDArray[np.uint8]:
    """Trinary map_server image, top row = highest y: occupied 0, free 254, unknown 205."""
    cells = grid.cells
    img = np.full(cells.shape, PGM_UNKNOWN, dtype=np.uint8)
    img[cells > occupied] = PGM_OCCUPIED
    img[cells < free] = PGM_FREE
    flipped: npt.NDArray[np.uint8] = np.ascontiguousarray(img[::-1])
    return flipped


def png_pixels(grid: OccupancyGrid) -> npt.NDArray[np.uint8]:
    """Grey levels of the log-odds, top row = highest y: free white, occupied black."""
    grey = 128 - grid.cells.astype(np.int16)
    out: npt.NDArray[np.uint8] = np.ascontiguousarray(np.clip(grey, 0, 255)[::-1]).astype(np.uint8)
    return out


def known_area(grid: OccupancyGrid, margin_cells: int) -> OccupancyGrid:
    """The part of `grid` around its known (non-zero) cells, `margin_cells` wider on each side
    within the grid; the whole grid when nothing is known."""
    rows = np.flatnonzero(grid.cells.any(axis=1))
    cols = np.flatnonzero(grid.cells.any(axis=0))
    if rows.size == 0:
        return grid
    r0, r1 = max(0, rows[0] - margin_cells), min(grid.height, rows[-1] + 1 + margin_cells)
    c0, c1 = max(0, cols[0] - margin_cells), min(grid.width, cols[-1] + 1 + margin_cells)
    return OccupancyGrid(
        grid.cells[r0:r1, c0:c1],
        grid.origin_x_m + c0 * grid.cell_size_m,
        grid.origin_y_m + r0 * grid.cell_size_m,
        grid.cell_size_m,
        grid.t,
    )


@router.get("/map", response_model=MapPublic, responses=NO_MAP)
def get_map(state: StateDep) -> MapPublic:
    layer = state.map_layer()
    if layer is None:
        raise HTTPException(
            404, "no map yet: nothing has been received on SLAM_MAP or SLAM_MAP_TILES"
        )
    height, width = layer.cells.shape
    return MapPublic(
        width=int(width),
        height=int(height),
        cell_size_m=round(layer.cell_size_m, 6),
        origin_x_m=round(layer.origin_x_m, 6),
        origin_y_m=round(layer.origin_y_m, 6),
        t=layer.t,
        version=layer.version,
        known_fraction=float(np.count_nonzero(layer.cells) / max(1, layer.cells.size)),
    )


def png_response(grid: OccupancyGrid) -> Response:
    """`grid` as a PNG answer (`png_pixels`); headers `X-Map-Origin` ("x,y" of the image's
    lower-left corner, m, map frame) and `X-Map-Cell-Size` (m) place it."""
    buf = io.BytesIO()
    Image.fromarray(png_pixels(grid)).save(buf, format="PNG")
    headers = {
        "X-Map-Origin": f"{grid.origin_x_m:.6f},{grid.origin_y_m:.6f}",
        "X-Map-Cell-Size": f"{grid.cell_size_m:.6f}",
    }
    return Response(buf.getvalue(), media_type="image/png", headers=headers)


@router.get(
    "/map.png", response_class=Response, responses={200: {"content": {"image/png": {}}}, **NO_MAP}
)
def get_map_png(
    state: StateDep,
    full: bool = Query(default=False, description="the whole grid, not only the known area"),
) -> Response:
    """The map as a grey image (north up), cropped to the known area with a small margin
    (`full=true`: the whole grid), placed by its `X-Map-Origin` and `X-Map-Cell-Size` headers."""
    grid = _grid(state)
    if not full:
        grid = known_area(grid, PNG_MARGIN_CELLS)
    return png_response(grid)


@router.get(
    "/map.pgm",
    response_class=Response,
    responses={200: {"content": {"image/x-portable-graymap": {}}}, **NO_MAP},
)
def get_map_pgm(runtime: RuntimeDep) -> Response:
    """Binary PGM (P5) for ROS map_server / Nav2; pair it with `map.yaml`."""
    s = runtime.settings
    img = pgm_pixels(_grid(runtime.state), s.map_occupied_logodds, s.map_free_logodds)
    height, width = img.shape
    data = f"P5\n{width} {height}\n255\n".encode() + img.tobytes()
    return Response(
        data,
        media_type="image/x-portable-graymap",
        headers={"Content-Disposition": 'attachment; filename="map.pgm"'},
    )


@router.get(
    "/map.yaml",
    response_class=PlainTextResponse,
    responses={200: {"content": {"application/x-yaml": {}}}, **NO_MAP},
)
def get_map_yaml(state: StateDep) -> PlainTextResponse:
    """map_server metadata; `image: map.pgm` is relative to the YAML file."""
    grid = _grid(state)
    meta = {
        "image": "map.pgm",
        "mode": "trinary",
        "resolution": round(float(grid.cell_size_m), 6),
        "origin": [round(float(grid.origin_x_m), 6), round(float(grid.origin_y_m), 6), 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    return PlainTextResponse(
        yaml.safe_dump(meta, sort_keys=False),
        media_type="application/x-yaml",
        headers={"Content-Disposition": 'attachment; filename="map.yaml"'},
    )
