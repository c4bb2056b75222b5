"""`/api/maps`: a library of saved maps (like the MBot web app's), and SLAM's map actions.

`POST /api/maps {name}` saves the current SLAM_MAP under `DATA_DIR/maps/NAME/` as a ROS
map_server pair (`map.yaml`, `map.pgm`, and `map.png`); `POST /api/maps/{name}/load` makes
SLAM localize on it (MBOT_SYSTEM_RESET in localization-only mode: the map stays fixed);
`POST /api/slam/new-map` starts a blank map (the only action that clears one).
"""

from __future__ import annotations

import shutil
import time
from typing import Annotated, Any

import yaml
from fastapi import APIRouter, HTTPException
from fastapi import Path as PathParam
from pydantic import BaseModel, Field

from botlab import channels as ch
from botlab.messages import SlamStatus
from server.api.deps import CommandsDep, RuntimeDep, StateDep
from server.api.guards import unprocessable
from server.api.models import Accepted, Strict
from server.api.runtime import Runtime
from server.core.datadir import MAP_NAME, DataDir, MapNameError
from server.core.security import CONTROL, CONTROL_RESPONSES, ERROR_BODY
from server.slam.mapio import write_map

router = APIRouter(tags=["map"])

NOT_FOUND: dict[int | str, dict[str, Any]] = {404: {"description": "no such map", **ERROR_BODY}}
CONFLICT: dict[int | str, dict[str, Any]] = {
    409: {"description": "a map of that name exists (overwrite: true replaces it)", **ERROR_BODY},
    404: {"description": "no map yet (nothing on SLAM_MAP)", **ERROR_BODY},
}
NAME_PATTERN = MAP_NAME.pattern
MapName = Annotated[str, PathParam(pattern=NAME_PATTERN, description="a saved map's name")]


class MapSave(Strict):
    """Save the current map under a name."""

    name: str = Field(pattern=NAME_PATTERN, description="letters, digits, _ . -; at most 64")
    overwrite: bool = Field(default=False, description="replace a saved map of that name")


class SavedMap(BaseModel):
    name: str
    width: int
    height: int
    cell_size_m: float
    origin_x_m: float
    origin_y_m: float
    saved_s: float = Field(description="when it was saved, s (wall clock)")
    yaml_path: str = Field(
        description="its map.yaml, relative to the server's data directory (absolute paths of "
        "the server's disk are not shown to readers)"
    )


class MapLibrary(BaseModel):
    maps: list[SavedMap]
    localizing_on: str | None = Field(description="the saved map SLAM localizes on, if any")


def _data(runtime: Runtime) -> DataDir:
    assert runtime.data is not None
    return runtime.data


def _describe(data: DataDir, name: str) -> SavedMap:
    path = data.map_yaml(name)
    meta = yaml.safe_load(path.read_text())
    image = path.parent / "map.pgm"
    from PIL import Image

    with Image.open(image) as img:
        width, height = img.size
    return SavedMap(
        name=name,
        width=width,
        height=height,
        cell_size_m=float(meta["resolution"]),
        origin_x_m=float(meta["origin"][0]),
        origin_y_m=float(meta["origin"][1]),
        saved_s=path.stat().st_mtime,
        yaml_path=path.relative_to(data.root).as_posix(),
    )


def _dir(data: DataDir, name: str) -> Any:
    try:
        return data.map_dir(name)
    except MapNameError as exc:
        raise unprocessable(str(exc), "path", "name") from None


@router.get("/maps", response_model=MapLibrary)
def list_maps(runtime: RuntimeDep) -> MapLibrary:
    data = _data(runtime)
    maps = []
    for name in data.saved_maps():
        try:
            maps.append(_describe(data, name))
        except (OSError, ValueError, KeyError, TypeError):
            continue  # a damaged folder is not listed
    slam = runtime.state.status.latest(ch.SLAM_STATUS, SlamStatus)
    path = "" if slam is None else slam.map_path
    localizing = next((m.name for m in maps if path and str(data.map_yaml(m.name)) == path), None)
    return MapLibrary(maps=maps, localizing_on=localizing)


@router.post(
    "/maps",
    response_model=SavedMap,
    status_code=201,
    dependencies=CONTROL,
    responses={**CONTROL_RESPONSES, **CONFLICT},
)
def save_map(body: MapSave, runtime: RuntimeDep, state: StateDep) -> SavedMap:
    """Save the current SLAM_MAP (PGM + YAML + PNG) under `name`."""
    grid = state.occupancy_grid()
    if grid is None:
        raise HTTPException(404, "no map yet: nothing has been received on SLAM_MAP")
    data = _data(runtime)
    folder = _dir(data, body.name)
    if folder.exists() and not body.overwrite:
        raise HTTPException(409, f"a map called {body.name!r} exists (overwrite: true)")
    staging = folder.with_name(f".{body.name}.{time.time_ns()}")
    write_map(grid, staging / "map")
    if folder.exists():
        shutil.rmtree(folder)
    staging.rename(folder)
    return _describe(data, body.name)


@router.delete(
    "/maps/{name}",
    response_model=Accepted,
    dependencies=CONTROL,
    responses={**CONTROL_RESPONSES, **NOT_FOUND},
)
def delete_map(name: MapName, runtime: RuntimeDep) -> Accepted:
    folder = _dir(_data(runtime), name)
    if not (folder / "map.yaml").exists():
        raise HTTPException(404, f"no saved map {name!r}")
    shutil.rmtree(folder)
    return Accepted(detail=f"deleted {name}")


@router.post(
    "/maps/{name}/load",
    response_model=Accepted,
    status_code=202,
    dependencies=CONTROL,
    responses={**CONTROL_RESPONSES, **NOT_FOUND},
)
def load_map(name: MapName, runtime: RuntimeDep, commands: CommandsDep) -> Accepted:
    """SLAM localizes on the saved map (localization only: the map is not changed)."""
    data = _data(runtime)
    _dir(data, name)
    path = data.map_yaml(name)
    if not path.exists():
        raise HTTPException(404, f"no saved map {name!r}")
    commands.localize_on(str(path))
    return Accepted(detail=f"SLAM localizes on {name} (MBOT_SYSTEM_RESET, localization only)")


@router.post(
    "/slam/new-map",
    response_model=Accepted,
    status_code=202,
    dependencies=CONTROL,
    responses=CONTROL_RESPONSES,
)
def new_map(commands: CommandsDep) -> Accepted:
    """Start a blank map in full SLAM mode (the current one is lost unless saved first)."""
    commands.new_map()
    return Accepted(detail="SLAM starts a new, blank map (MBOT_SYSTEM_RESET, full SLAM)")
