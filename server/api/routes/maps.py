"""The SLAM map: metadata, PNG, and the ROS map_server pair (PGM + YAML, loadable by Nav2)."""

from __future__ import annotations

import io

import numpy as np
import numpy.typing as npt
import yaml
from fastapi import APIRouter, HTTPException
from fastapi.responses import PlainTextResponse, Response
from PIL import Image

from botlab.types import OccupancyGrid
from server.api.deps import RuntimeDep, StateDep
from server.api.models import MapPublic

router = APIRouter(tags=["map"])

PGM_OCCUPIED, PGM_FREE, PGM_UNKNOWN = 0, 254, 205


def _grid(state: StateDep) -> OccupancyGrid:
    grid = state.occupancy_grid()
    if grid is None:
        raise HTTPException(404, "no map yet: nothing has been received on SLAM_MAP")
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


@router.get("/map", response_model=MapPublic)
def get_map(state: StateDep) -> MapPublic:
    layer = state.map_layer()
    if layer is None:
        raise HTTPException(404, "no map yet: nothing has been received on SLAM_MAP")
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
    """`grid` as a PNG answer (`png_pixels`)."""
    buf = io.BytesIO()
    Image.fromarray(png_pixels(grid)).save(buf, format="PNG")
    return Response(buf.getvalue(), media_type="image/png")


@router.get("/map.png", response_class=Response, responses={200: {"content": {"image/png": {}}}})
def get_map_png(state: StateDep) -> Response:
    return png_response(_grid(state))


@router.get("/map.pgm", response_class=Response)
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


@router.get("/map.yaml", response_class=PlainTextResponse)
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
