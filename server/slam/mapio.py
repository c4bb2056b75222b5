"""Map and trajectory files: PNG, PGM + YAML (ROS map_server), TUM and CSV trajectories."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import yaml
from PIL import Image

from botlab.types import OccupancyGrid, Pose2D

OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.196


def grid_to_image(grid: OccupancyGrid) -> np.ndarray:
    """(H, W) uint8 grey image, top row = highest y: 0 black occupied … 255 white free."""
    occupancy = (grid.cells.astype(np.float64) + 127.0) / 254.0
    return np.clip(np.rint(255.0 * (1.0 - occupancy)), 0, 255).astype(np.uint8)[::-1].copy()


def image_to_cells(image: np.ndarray, negate: bool = False) -> np.ndarray:
    """The inverse of `grid_to_image`: (H, W) uint8, top row first → int8 cells, row 0 lowest."""
    pixels = image.astype(np.float64)
    occupancy = pixels / 255.0 if negate else (255.0 - pixels) / 255.0
    cells = np.clip(np.rint((occupancy - 0.5) * 254.0), -127, 127).astype(np.int8)
    return cells[::-1].copy()


def write_map(grid: OccupancyGrid, stem: Path) -> list[Path]:
    """Write `stem`.png, `stem`.pgm and `stem`.yaml (ROS map_server); returns the paths."""
    stem.parent.mkdir(parents=True, exist_ok=True)
    image = Image.fromarray(grid_to_image(grid), mode="L")
    png, pgm, meta = stem.with_suffix(".png"), stem.with_suffix(".pgm"), stem.with_suffix(".yaml")
    image.save(png)
    image.save(pgm)
    description = {
        "image": pgm.name,
        "mode": "trinary",
        "resolution": float(grid.cell_size_m),
        "origin": [float(grid.origin_x_m), float(grid.origin_y_m), 0.0],
        "negate": 0,
        "occupied_thresh": OCCUPIED_THRESH,
        "free_thresh": FREE_THRESH,
    }
    meta.write_text(yaml.safe_dump(description, sort_keys=False))
    return [png, pgm, meta]


def read_map(yaml_path: str | Path) -> OccupancyGrid:
    """Read a ROS map_server map (YAML + image) as an int8 grid.

    Raises:
        ValueError: when the YAML lacks `image`, `resolution` or `origin`.
    """
    yaml_path = Path(yaml_path)
    meta = yaml.safe_load(yaml_path.read_text())
    if not isinstance(meta, dict) or not {"image", "resolution", "origin"} <= meta.keys():
        raise ValueError(f"{yaml_path}: not a map_server YAML (needs image, resolution, origin)")
    image_path = Path(meta["image"])
    if not image_path.is_absolute():
        image_path = yaml_path.parent / image_path
    image = np.asarray(Image.open(image_path).convert("L"))
    cells = image_to_cells(image, bool(meta.get("negate", 0)))
    origin = meta["origin"]
    return OccupancyGrid(cells, float(origin[0]), float(origin[1]), float(meta["resolution"]))


def yaw_to_quaternion(theta_rad: float) -> tuple[float, float, float, float]:
    """(qx, qy, qz, qw) of a rotation by theta about z."""
    return 0.0, 0.0, math.sin(theta_rad / 2), math.cos(theta_rad / 2)


def write_tum(poses: Sequence[Pose2D], path: Path) -> None:
    """TUM trajectory text: `t x y z qx qy qz qw` per line (s, m)."""
    lines = ["# t x y z qx qy qz qw"]
    for p in poses:
        qx, qy, qz, qw = yaw_to_quaternion(p.theta)
        lines.append(f"{p.t:.6f} {p.x:.6f} {p.y:.6f} 0 {qx:.6f} {qy:.6f} {qz:.6f} {qw:.6f}")
    path.write_text("\n".join(lines) + "\n")


def read_tum(path: Path) -> list[Pose2D]:
    """Read a TUM trajectory (planar: yaw from the quaternion)."""
    poses = []
    for line in path.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        t, x, y, _z, qx, qy, qz, qw = (float(v) for v in line.split()[:8])
        theta = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        poses.append(Pose2D(x, y, theta, t))
    return poses


def write_csv(poses: Sequence[Pose2D], path: Path, header: str = "t_s,x_m,y_m,theta_rad") -> None:
    """CSV trajectory with a header line."""
    rows = [header] + [f"{p.t:.6f},{p.x:.6f},{p.y:.6f},{p.theta:.6f}" for p in poses]
    path.write_text("\n".join(rows) + "\n")
