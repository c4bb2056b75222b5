"""Regenerate the shipped worlds (`python bot/worlds/make_worlds.py`): ROS map_server YAML + PGM.

Pixels follow map_saver: 254 free, 0 occupied, 205 unknown (negate 0, thresholds 0.65 / 0.196).
Every world is generated from a fixed seed, so rerunning the script reproduces the files.

- maze: 10 × 10 cells of 0.5 m (0.45 m corridors, 0.05 m walls) = 5 m × 5 m at 0.025 m/cell,
  a depth-first maze with some walls knocked out so that it has loops, unknown margin outside.
- yard: 8 m × 8 m fenced field at 0.025 m/cell with round tree trunks of radius 0.04–0.25 m.
- square: 3 m × 3 m walled room at 0.025 m/cell; the start leaves 1 m all round for the
  1 m × 1 m calibration square (driven CCW from the start).
- empty: 14 m × 14 m of free floor at 0.05 m/cell; from the start nothing is within LIDAR range.
- office: a 44 m × 34 m office floor at 0.05 m/cell: a 2 m corridor ring and a central corridor
  (two loops, and the ring itself), offices along them with 1 m doors (some shut), desks and
  cabinets in the rooms; the corridor centre lines are `OFFICE_*` below (the scripted drive in
  `bot/sim/office_drive.py` follows them).
"""

from __future__ import annotations

import itertools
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


OFFICE_SIZE_M = (44.0, 34.0)
OFFICE_RING_M = (6.0, 6.0, 38.0, 28.0)
"""Outer edge (x0, y0, x1, y1) of the 2 m corridor ring, m."""
OFFICE_CORRIDOR_M = 2.0
OFFICE_CENTRE_X_M = 21.0
"""West edge of the central north-south corridor, m."""
OFFICE_WALL_M = 0.15
OFFICE_DOOR_M = 1.0


def _box(px: U8, res: float, x0: float, y0: float, x1: float, y1: float, value: int) -> None:
    """Fill the world box [x0, x1] × [y0, y1] (m, row 0 = lowest y)."""
    c0, c1 = round(x0 / res), max(round(x0 / res) + 1, round(x1 / res))
    r0, r1 = round(y0 / res), max(round(y0 / res) + 1, round(y1 / res))
    px[max(r0, 0) : r1, max(c0, 0) : c1] = value


def _wall_x(px: U8, res: float, x0: float, x1: float, y: float) -> None:
    """A horizontal wall from x0 to x1 at y."""
    _box(px, res, x0, y - OFFICE_WALL_M / 2, x1, y + OFFICE_WALL_M / 2, OCCUPIED)


def _wall_y(px: U8, res: float, x: float, y0: float, y1: float) -> None:
    """A vertical wall from y0 to y1 at x."""
    _box(px, res, x - OFFICE_WALL_M / 2, y0, x + OFFICE_WALL_M / 2, y1, OCCUPIED)


def _door(px: U8, res: float, x: float, y: float, along_x: bool) -> None:
    """A door opening centred at (x, y) in a wall running along x (or along y)."""
    half, deep = OFFICE_DOOR_M / 2, OFFICE_WALL_M
    if along_x:
        _box(px, res, x - half, y - deep, x + half, y + deep, FREE)
    else:
        _box(px, res, x - deep, y - half, x + deep, y + half, FREE)


def _row_of_rooms(
    px: U8,
    res: float,
    rng: np.random.Generator,
    span: tuple[float, float],
    depth: tuple[float, float],
    door_y: float,
    along_x: bool,
) -> None:
    """Rooms side by side along a corridor: partitions across `depth`, a door each at
    `door_y` (the corridor-side wall), some shut; desks and cabinets inside."""
    a, b = span
    width = (b - a) / max(1, round((b - a) / float(rng.uniform(4.0, 5.5))))
    edges = np.arange(a, b + 1e-6, width)
    lo, hi = min(depth), max(depth)
    for k, (e0, e1) in enumerate(itertools.pairwise(edges)):
        if k > 0:
            if along_x:
                _wall_y(px, res, e0, lo, hi)
            else:
                _wall_x(px, res, lo, hi, e0)
        shut = rng.random() < 0.2
        if not shut:
            offset = float(rng.uniform(0.9, (e1 - e0) - 0.9))
            if along_x:
                _door(px, res, e0 + offset, door_y, along_x=True)
            else:
                _door(px, res, door_y, e0 + offset, along_x=False)
        for _ in range(int(rng.integers(1, 4))):
            w, d = float(rng.uniform(0.5, 1.6)), float(rng.uniform(0.4, 0.8))
            u = float(rng.uniform(e0 + 0.5, e1 - 0.5 - w))
            v = float(rng.uniform(lo + 0.6, hi - 0.6 - d))
            if along_x:
                _box(px, res, u, v, u + w, v + d, OCCUPIED)
            else:
                _box(px, res, v, u, v + d, u + w, OCCUPIED)


def make_office(out_dir: Path) -> None:
    """An office floor: a corridor ring and a central corridor (two loops), rooms, doors."""
    res = 0.05
    width_m, height_m = OFFICE_SIZE_M
    rx0, ry0, rx1, ry1 = OFFICE_RING_M
    c, cx = OFFICE_CORRIDOR_M, OFFICE_CENTRE_X_M
    px = np.full((round(height_m / res), round(width_m / res)), FREE, dtype=np.uint8)
    wall = OFFICE_WALL_M
    # Exterior walls, then the ring's outer and inner walls and the central corridor's walls.
    _wall_x(px, res, 0, width_m, wall / 2)
    _wall_x(px, res, 0, width_m, height_m - wall / 2)
    _wall_y(px, res, wall / 2, 0, height_m)
    _wall_y(px, res, width_m - wall / 2, 0, height_m)
    for x0, y0, x1, y1 in ((rx0, ry0, rx1, ry1), (rx0 + c, ry0 + c, rx1 - c, ry1 - c)):
        _wall_x(px, res, x0, x1, y0)
        _wall_x(px, res, x0, x1, y1)
        _wall_y(px, res, x0, y0, y1)
        _wall_y(px, res, x1, y0, y1)
    _wall_y(px, res, cx, ry0 + c, ry1 - c)
    _wall_y(px, res, cx + c, ry0 + c, ry1 - c)
    _box(px, res, cx + wall / 2, ry0 + c - wall, cx + c - wall / 2, ry0 + c + wall, FREE)
    _box(px, res, cx + wall / 2, ry1 - c - wall, cx + c - wall / 2, ry1 - c + wall, FREE)
    rng = np.random.default_rng(4440)
    # Outer rooms: between the exterior and the ring, doors onto the ring.
    _row_of_rooms(px, res, rng, (rx0, rx1), (wall, ry0), ry0, along_x=True)
    _row_of_rooms(px, res, rng, (rx0, rx1), (ry1, height_m - wall), ry1, along_x=True)
    _row_of_rooms(px, res, rng, (wall, height_m - wall), (wall, rx0), rx0, along_x=False)
    _row_of_rooms(px, res, rng, (wall, height_m - wall), (rx1, width_m - wall), rx1, along_x=False)
    # Inner rooms: two blocks inside the ring, split along y, doors onto the ring.
    mid_y = (ry0 + ry1) / 2
    for x0, x1 in ((rx0 + c, cx), (cx + c, rx1 - c)):
        _wall_x(px, res, x0, x1, mid_y)
        _row_of_rooms(px, res, rng, (x0, x1), (ry0 + c, mid_y), ry0 + c, along_x=True)
        _row_of_rooms(px, res, rng, (x0, x1), (mid_y, ry1 - c), ry1 - c, along_x=True)
    # The rooms beside the central corridor have doors onto it too (a corridor with plain
    # walls for 18 m would be unlike an office, and featureless along its length).
    for wall_x in (cx, cx + c):
        for y in np.arange(ry0 + c + 2.0, ry1 - c - 1.0, float(rng.uniform(3.0, 4.5))):
            if abs(y - mid_y) > 1.0:
                _door(px, res, wall_x, float(y) + float(rng.uniform(-0.5, 0.5)), along_x=False)
    # The ring's corners stay open; the corridors keep their width clear of furniture.
    for x0, y0, x1, y1 in (
        (rx0, ry0, rx1, ry0 + c),
        (rx0, ry1 - c, rx1, ry1),
        (rx0, ry0, rx0 + c, ry1),
        (rx1 - c, ry0, rx1, ry1),
        (cx, ry0, cx + c, ry1),
    ):
        _box(px, res, x0 + wall / 2, y0 + wall / 2, x1 - wall / 2, y1 - wall / 2, FREE)
    start = (rx0 + c / 2, ry0 + c + 2.0, math.pi / 2)
    save_world(
        out_dir,
        "office",
        px,
        res,
        (0.0, 0.0),
        start,
        f"Office floor {width_m:.0f} m x {height_m:.0f} m: corridor ring and central corridor "
        "(two loops), offices with doors",
    )


def main(out_dir: Path = HERE) -> None:
    """Write every shipped world into `out_dir`."""
    make_maze(out_dir)
    make_yard(out_dir)
    make_square(out_dir)
    make_empty(out_dir)
    make_office(out_dir)


if __name__ == "__main__":
    main()
