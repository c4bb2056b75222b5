"""Worlds: occupancy images in the ROS map_server format (YAML + PGM/PNG).

Any ROS map YAML is a world. Keys read (as map_server does): `image` (relative to the YAML),
`resolution` (m/cell), `origin` ([x, y, yaw]: world pose of the lower-left pixel; yaw must be 0),
`negate`, `occupied_thresh`, `free_thresh`, `mode` (trinary, scale or raw). One extra key that ROS
ignores: `start_pose: [x, y, theta]` (m, m, rad), where the robot starts.

A pixel's occupancy probability is p = (255 − v) / 255 (p = v / 255 when `negate` is 1); p >
occupied_thresh is occupied, p < free_thresh is free, anything between is unknown. In the sim,
unknown cells are solid (so nothing leaves a map through its unknown border), and so is
everything outside the image.

Rows: the image's top row is the highest y; `World.occupied` is flipped so that row 0 is the
lowest y, like `botlab.types.OccupancyGrid`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml
from PIL import Image

from botlab.types import OccupancyGrid, Pose2D

WORLDS_DIR = Path(__file__).resolve().parent / "worlds"
WORLD_NAMES: tuple[str, ...] = ("maze", "yard", "square", "empty", "office")
"""Worlds shipped in `bot/worlds/` (`<name>.yaml` + its image)."""

BoolArray = npt.NDArray[np.bool_]


class WorldError(ValueError):
    """A world that cannot be loaded (missing file, bad YAML, unusable image)."""


@dataclass(frozen=True, eq=False)
class World:
    """A static 2-D world for the sim.

    Attributes:
        name: Shipped name, or the YAML's stem.
        occupied: (H, W) bool, True where solid (occupied or unknown); row 0 is the lowest y,
            column 0 the lowest x.
        resolution_m: Side of one cell, m.
        origin_x_m: World x of the outer corner of cell (0, 0), m.
        origin_y_m: World y of the outer corner of cell (0, 0), m.
        start: Start pose of the robot, world frame.
        unknown: (H, W) bool, True where the image said neither free nor occupied (these cells
            are also True in `occupied`).
    """

    name: str
    occupied: BoolArray
    resolution_m: float
    origin_x_m: float
    origin_y_m: float
    start: Pose2D
    unknown: BoolArray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))

    @property
    def height(self) -> int:
        """Rows (cells along y)."""
        return int(self.occupied.shape[0])

    @property
    def width(self) -> int:
        """Columns (cells along x)."""
        return int(self.occupied.shape[1])

    @property
    def size_m(self) -> tuple[float, float]:
        """(width, height) of the map, m."""
        return self.width * self.resolution_m, self.height * self.resolution_m

    def cell_of(self, x_m: float, y_m: float) -> tuple[int, int]:
        """(row, col) of the cell holding world point (x, y); may be outside the grid."""
        col = math.floor((x_m - self.origin_x_m) / self.resolution_m)
        row = math.floor((y_m - self.origin_y_m) / self.resolution_m)
        return row, col

    def is_occupied_xy(self, x_m: float, y_m: float) -> bool:
        """True if (x, y) is in a solid cell or outside the map."""
        row, col = self.cell_of(x_m, y_m)
        if not (0 <= row < self.height and 0 <= col < self.width):
            return True
        return bool(self.occupied[row, col])

    def free_area_m2(self) -> float:
        """Area of the free cells, m²."""
        return float(np.count_nonzero(~self.occupied)) * self.resolution_m**2

    def to_occupancy_grid(self, t: float = 0.0) -> OccupancyGrid:
        """The world as an MBot-convention grid: +127 occupied, −127 free, 0 unknown."""
        cells = np.where(self.occupied, np.int8(127), np.int8(-127)).astype(np.int8)
        if self.unknown.shape == self.occupied.shape:
            cells[self.unknown] = 0
        return OccupancyGrid(cells, self.origin_x_m, self.origin_y_m, self.resolution_m, t)


def world_yaml_path(name_or_path: str | Path) -> Path:
    """The YAML of a shipped world name, or the given path."""
    if isinstance(name_or_path, str) and name_or_path in WORLD_NAMES:
        return WORLDS_DIR / f"{name_or_path}.yaml"
    path = Path(name_or_path)
    if not path.is_file():
        known = ", ".join(WORLD_NAMES)
        raise WorldError(f"no world {str(name_or_path)!r}: not a shipped name ({known}) nor a file")
    return path


def load_world(name_or_path: str | Path) -> World:
    """Load a shipped world by name (see `WORLD_NAMES`) or any ROS map YAML by path.

    Raises:
        WorldError: The YAML or image is missing or invalid.
    """
    path = world_yaml_path(name_or_path)
    try:
        meta = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise WorldError(f"cannot read map YAML {path}: {exc}") from exc
    if not isinstance(meta, dict):
        raise WorldError(f"map YAML {path} is not a mapping")
    return world_from_meta(meta, path)


def _float(meta: dict[str, Any], key: str, default: float | None, path: Path) -> float:
    value = meta.get(key, default)
    if value is None:
        raise WorldError(f"map YAML {path} lacks {key!r}")
    try:
        return float(value)
    except (TypeError, ValueError) as exc:
        raise WorldError(f"map YAML {path}: {key!r} is not a number: {value!r}") from exc


def world_from_meta(meta: dict[str, Any], path: Path) -> World:
    """Build a World from a parsed map YAML (`path` locates the image)."""
    if "image" not in meta:
        raise WorldError(f"map YAML {path} lacks 'image'")
    resolution = _float(meta, "resolution", None, path)
    if not resolution > 0:
        raise WorldError(f"map YAML {path}: resolution must be > 0, got {resolution}")
    origin = meta.get("origin", [0.0, 0.0, 0.0])
    if not isinstance(origin, list | tuple) or len(origin) < 2:
        raise WorldError(f"map YAML {path}: origin must be [x, y, yaw], got {origin!r}")
    if len(origin) > 2 and abs(float(origin[2])) > 1e-9:
        raise WorldError(f"map YAML {path}: a rotated origin (yaw {origin[2]}) is not supported")
    occupied, unknown = read_occupancy_image(
        path.parent / str(meta["image"]),
        negate=bool(int(meta.get("negate", 0))),
        occupied_thresh=_float(meta, "occupied_thresh", 0.65, path),
        free_thresh=_float(meta, "free_thresh", 0.196, path),
        mode=str(meta.get("mode", "trinary")),
    )
    origin_x, origin_y = float(origin[0]), float(origin[1])
    solid = occupied | unknown
    start_raw = meta.get("start_pose")
    if start_raw is not None:
        if not isinstance(start_raw, list | tuple) or len(start_raw) != 3:
            raise WorldError(f"map YAML {path}: start_pose must be [x, y, theta]")
        start = Pose2D(float(start_raw[0]), float(start_raw[1]), float(start_raw[2]))
    else:
        start = _default_start(solid, resolution, origin_x, origin_y)
    return World(path.stem, solid, resolution, origin_x, origin_y, start, unknown)


def read_occupancy_image(
    image_path: Path,
    *,
    negate: bool,
    occupied_thresh: float,
    free_thresh: float,
    mode: str = "trinary",
) -> tuple[BoolArray, BoolArray]:
    """Read a map image into (occupied, unknown) masks, row 0 = lowest y.

    Colour images are averaged over their colour channels; a pixel with alpha < 128 is unknown.
    """
    try:
        with Image.open(image_path) as img:
            img.load()
            alpha = np.asarray(img.getchannel("A")) if "A" in img.getbands() else None
            gray = np.asarray(img.convert("RGB"), dtype=np.float64).mean(axis=2)
    except (OSError, ValueError) as exc:
        raise WorldError(f"cannot read map image {image_path}: {exc}") from exc
    if mode == "raw":
        occupied = (gray > occupied_thresh * 100.0) & (gray <= 100.0)
        free = gray < free_thresh * 100.0
    elif mode in ("trinary", "scale"):
        p = gray / 255.0 if negate else (255.0 - gray) / 255.0
        occupied = p > occupied_thresh
        free = p < free_thresh
    else:
        raise WorldError(f"map mode {mode!r} is not one of trinary, scale, raw")
    unknown = ~(occupied | free)
    if alpha is not None:
        unknown |= alpha < 128
        occupied &= ~unknown
    return np.flipud(occupied).copy(), np.flipud(unknown).copy()


def _default_start(
    solid: BoolArray, resolution_m: float, origin_x_m: float, origin_y_m: float
) -> Pose2D:
    """Without `start_pose`: the free cell with the most clearance nearest the map's centre."""
    from scipy import ndimage

    if solid.all():
        raise WorldError("the map has no free cell to start in")
    clearance = ndimage.distance_transform_edt(~solid)
    rows, cols = np.indices(solid.shape)
    centre_r, centre_c = (solid.shape[0] - 1) / 2, (solid.shape[1] - 1) / 2
    dist = np.hypot(rows - centre_r, cols - centre_c)
    roomy = clearance >= min(float(clearance.max()), 0.15 / resolution_m)
    score = np.where(roomy, dist, np.inf)
    row, col = np.unravel_index(int(np.argmin(score)), solid.shape)
    return Pose2D(
        origin_x_m + (col + 0.5) * resolution_m, origin_y_m + (row + 0.5) * resolution_m, 0.0
    )
