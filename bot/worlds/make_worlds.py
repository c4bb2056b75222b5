"""Regenerate the shipped worlds (`python bot/worlds/make_worlds.py`): ROS map_server YAML + PGM.

Pixels follow map_saver: 254 free, 0 occupied, 205 unknown (negate 0, thresholds 0.65 / 0.196).
Every world is generated from a fixed seed, so rerunning the script reproduces the files.

- maze: 10 × 10 cells of 0.5 m (0.45 m corridors, 0.05 m walls) = 5 m × 5 m at 0.025 m/cell,
  a depth-first maze with some walls knocked out so that it has loops, unknown margin outside.
- yard: 8 m × 8 m fenced field at 0.025 m/cell with round tree trunks of radius 0.04–0.25 m.
- square: 3 m × 3 m walled room at 0.025 m/cell; the start leaves 1 m all round for the
  1 m × 1 m calibration square (driven CCW from the start).
- empty: 14 m × 14 m of free floor at 0.05 m/cell; from the start nothing is within LIDAR range.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import numpy.typing as npt
import yaml
from PIL import Image

HERE = Path(__file__).resolve().parent
FREE, OCCUPIED, UNKNOWN = 254, 0, 205

U8 = npt.NDArray[np.uint8]


def save_world(
    out_dir: Path,
    name: str,
    pixels_lowest_y_first: U8,
    resolution_m: float,
    origin_xy_m: tuple[float, float],
    start_pose: tuple[float, float, float],
    comment: str,
) -> None:
    """Write `<name>.pgm` and `<name>.yaml` (the array's row 0 is the lowest y)."""
    Image.fromarray(np.flipud(pixels_lowest_y_first), mode="L").save(out_dir / f"{name}.pgm")
    meta = {
        "image": f"{name}.pgm",
        "resolution": resolution_m,
        "origin": [round(origin_xy_m[0], 6), round(origin_xy_m[1], 6), 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "mode": "trinary",
        "start_pose": [round(v, 4) for v in start_pose],
    }
    text = f"# {comment}\n# start_pose [x m, y m, theta rad] is BotLab's; ROS ignores it.\n"
    (out_dir / f"{name}.yaml").write_text(text + yaml.safe_dump(meta, sort_keys=False))


def make_maze(
    out_dir: Path, cells: int = 10, pitch: int = 20, wall: int = 2, margin: int = 4
) -> None:
    """A loopy depth-first maze of `cells` × `cells` (pitch and wall in pixels at 0.025 m)."""
    res = 0.025
    rng = np.random.default_rng(550)
    # east[r, c]: wall between (r, c) and (r, c + 1); north[r, c]: between (r, c) and (r + 1, c).
    east = np.ones((cells, cells), dtype=bool)
    north = np.ones((cells, cells), dtype=bool)
    seen = np.zeros((cells, cells), dtype=bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    while stack:
        r, c = stack[-1]
        options = [
            (nr, nc)
            for nr, nc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1))
            if 0 <= nr < cells and 0 <= nc < cells and not seen[nr, nc]
        ]
        if not options:
            stack.pop()
            continue
        nr, nc = options[int(rng.integers(len(options)))]
        if nr != r:
            north[min(r, nr), c] = False
        else:
            east[r, min(c, nc)] = False
        seen[nr, nc] = True
        stack.append((nr, nc))
    # Loops: knock out a share of the remaining inner walls.
    east[:, :-1] &= rng.random((cells, cells - 1)) > 0.15
    north[:-1, :] &= rng.random((cells - 1, cells)) > 0.15
    inner = cells * pitch + wall
    size = inner + 2 * margin
    px = np.full((size, size), UNKNOWN, dtype=np.uint8)
    m = margin
    px[m : m + inner, m : m + inner] = OCCUPIED
    for r in range(cells):
        for c in range(cells):
            y0, x0 = m + wall + r * pitch, m + wall + c * pitch
            open_w = pitch - wall
            px[y0 : y0 + open_w, x0 : x0 + open_w] = FREE
            if c + 1 < cells and not east[r, c]:
                px[y0 : y0 + open_w, x0 + open_w : x0 + pitch] = FREE
            if r + 1 < cells and not north[r, c]:
                px[y0 + open_w : y0 + pitch, x0 : x0 + open_w] = FREE
    # Knock out the wall posts left isolated where four open cells meet.
    for r in range(cells - 1):
        for c in range(cells - 1):
            if not (east[r, c] or east[r + 1, c] or north[r, c] or north[r, c + 1]):
                y0 = m + wall + r * pitch + pitch - wall
                x0 = m + wall + c * pitch + pitch - wall
                px[y0 : y0 + wall, x0 : x0 + wall] = FREE
    origin = -(m + wall) * res
    half = (pitch - wall) * res / 2
    theta = 0.0 if not east[0, 0] else math.pi / 2
    save_world(
        out_dir,
        "maze",
        px,
        res,
        (origin, origin),
        (half, half, theta),
        f"BotLab-style maze: {cells}x{cells} cells of {pitch * res} m, walls {wall * res} m",
    )


def _disk(px: U8, res: float, cx: float, cy: float, radius: float, value: int) -> None:
    yy, xx = np.indices(px.shape)
    inside = np.hypot((xx + 0.5) * res - cx, (yy + 0.5) * res - cy) <= radius
    px[inside] = value


def make_yard(out_dir: Path, side_m: float = 8.0, n_trees: int = 22) -> None:
    """A fenced field with tree trunks of several sizes, at least 0.5 m apart."""
    res = 0.025
    fence = 2
    n_side = round(side_m / res) + 2 * fence
    px = np.full((n_side, n_side), FREE, dtype=np.uint8)
    px[:fence, :] = px[-fence:, :] = px[:, :fence] = px[:, -fence:] = OCCUPIED
    rng = np.random.default_rng(2015)
    radii = (0.04, 0.06, 0.08, 0.12, 0.18, 0.25)
    start = (1.0, 1.0, math.pi / 4)
    trees: list[tuple[float, float, float]] = []
    attempts = 0
    while len(trees) < n_trees and attempts < 10_000:
        attempts += 1
        radius = float(radii[int(rng.integers(len(radii)))])
        x, y = (float(v) for v in rng.uniform(0.4 + radius, side_m - 0.4 - radius, 2))
        if math.hypot(x - start[0], y - start[1]) < 1.0 + radius:
            continue
        if all(math.hypot(x - tx, y - ty) > radius + tr + 0.5 for tx, ty, tr in trees):
            trees.append((x, y, radius))
    offset = fence * res
    for x, y, radius in trees:
        _disk(px, res, x + offset, y + offset, radius, OCCUPIED)
    save_world(
        out_dir,
        "yard",
        px,
        res,
        (-offset, -offset),
        start,
        f"Outdoor yard {side_m} m square, fenced, {len(trees)} tree trunks",
    )


def make_square(out_dir: Path, side_m: float = 3.0) -> None:
    """A walled room with 1 m of floor around the calibration square."""
    res = 0.025
    wall = 2
    n_side = round(side_m / res) + 2 * wall
    px = np.full((n_side, n_side), FREE, dtype=np.uint8)
    px[:wall, :] = px[-wall:, :] = px[:, :wall] = px[:, -wall:] = OCCUPIED
    offset = wall * res
    save_world(
        out_dir,
        "square",
        px,
        res,
        (-offset, -offset),
        (1.0, 1.0, 0.0),
        f"Calibration room {side_m} m square; drive the 1 m square CCW from the start",
    )


def make_empty(out_dir: Path, side_m: float = 14.0) -> None:
    """Open floor, nothing within LIDAR range of the start (the map edge is 7 m away)."""
    res = 0.05
    n_side = round(side_m / res)
    px = np.full((n_side, n_side), FREE, dtype=np.uint8)
    save_world(
        out_dir,
        "empty",
        px,
        res,
        (-side_m / 2, -side_m / 2),
        (0.0, 0.0, 0.0),
        f"Empty floor {side_m} m square; the map edge (solid) is out of LIDAR range at the start",
    )


def main(out_dir: Path = HERE) -> None:
    """Write every shipped world into `out_dir`."""
    make_maze(out_dir)
    make_yard(out_dir)
    make_square(out_dir)
    make_empty(out_dir)


if __name__ == "__main__":
    main()
