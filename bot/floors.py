"""Office-like floors nobody tuned on: rooms, doors, corridors that form loops, clutter.

    floor = generate_floor(FloorSpec(seed=3, width_m=60.0, height_m=60.0))
    write_floor(floor, Path("floor-3.yaml"))      # ROS map_server YAML + PGM, like bot/worlds/

The floor is drawn at `resolution_m` (0.05 m) inside a solid outer wall:

1. a grid of corridors (1.6–2.4 m wide, 7–16 m apart) across the whole floor: every pair of
   neighbouring crossings is joined twice, so the corridors form loops;
2. each block between corridors is split (binary space partition) into rooms of 3–9 m sides
   with 0.1 m walls;
3. every room gets a 1 m door onto a corridor when one of its walls faces one; the other rooms
   get a door to a neighbouring room already reached (a random spanning tree); a few extra doors
   between rooms and second corridor doors for big rooms make loops through rooms; some blocks
   stay one open hall with pillars;
4. clutter: desks and cabinets against room walls, tables in big rooms, never in front of a door;
5. every free cell must be reachable by the robot: the cells its centre can reach (farther than
   `reach_radius_m` from any wall, connected to the start) grown by that radius are the floor;
   the rest (gaps behind desks narrower than the robot) is filled in, and `Floor.filled_m2` says how
   much.

The same spec gives the same floor, pixel for pixel (numpy's PCG64 seeded with `seed`). Pure:
numpy and scipy in, arrays out; `write_floor` is the only function that touches files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
from scipy import ndimage

BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int32]

FREE_PIXEL, OCCUPIED_PIXEL = 254, 0
"""map_saver's pixel values (negate 0, thresholds 0.65 / 0.196)."""

_CORRIDOR = 0
_SOLID = -1


@dataclass(frozen=True)
class FloorSpec:
    """What floor to draw.

    Attributes:
        seed: Seed of the floor's randomness; the same spec gives the same floor.
        width_m: Extent along x, m (outer walls included).
        height_m: Extent along y, m.
        resolution_m: Side of one pixel, m.
        wall_m: Wall thickness, m.
        door_m: Door width, m.
        corridor_width_m: (min, max) corridor width, m.
        corridor_spacing_m: (min, max) distance between neighbouring corridors' centre lines, m.
        room_side_m: (min, max) side of a room, m (a block is split until its sides are below a
            random value in this range, never into a side below the minimum).
        hall_fraction: Share of blocks left as one open hall with pillars.
        extra_door_fraction: Share of room-to-room walls that get a door beyond the spanning tree.
        reach_radius_m: Free cells the robot's centre cannot come within this distance of are
            filled in (the planner's default inflation radius, 0.12 m).
    """

    seed: int = 0
    width_m: float = 60.0
    height_m: float = 60.0
    resolution_m: float = 0.05
    wall_m: float = 0.1
    door_m: float = 1.0
    corridor_width_m: tuple[float, float] = (1.6, 2.4)
    corridor_spacing_m: tuple[float, float] = (7.0, 16.0)
    room_side_m: tuple[float, float] = (3.0, 9.0)
    hall_fraction: float = 0.12
    extra_door_fraction: float = 0.15
    reach_radius_m: float = 0.12

    def __post_init__(self) -> None:
        if not (self.width_m >= 12.0 and self.height_m >= 12.0):
            raise ValueError(
                f"a floor is at least 12 m a side, got {self.width_m} x {self.height_m}"
            )
        if self.width_m > 400.0 or self.height_m > 400.0:
            raise ValueError(
                f"a floor is at most 400 m a side, got {self.width_m} x {self.height_m}"
            )
        if not 0.01 <= self.resolution_m <= 0.2:
            raise ValueError(f"resolution_m must be in [0.01, 0.2], got {self.resolution_m}")


@dataclass(frozen=True, eq=False)
class Floor:
    """A generated floor.

    Attributes:
        spec: What was asked for.
        occupied: (H, W) bool, True where solid; row 0 is the lowest y, column 0 the lowest x.
        start_xy_m: Where the robot starts (a corridor crossing near the centre), m; the map's
            origin is (0, 0).
        rooms: Number of rooms (halls included).
        doors: Number of doors.
        filled_m2: Free area filled in because the robot could not reach it, m².
    """

    spec: FloorSpec
    occupied: BoolArray
    start_xy_m: tuple[float, float]
    rooms: int
    doors: int
    filled_m2: float
    corridors_x_m: tuple[float, ...] = field(default=())
    corridors_y_m: tuple[float, ...] = field(default=())

    @property
    def free_area_m2(self) -> float:
        """Area of the free cells, m²."""
        return float(np.count_nonzero(~self.occupied)) * self.spec.resolution_m**2


@dataclass
class _Room:
    r0: int
    r1: int
    c0: int
    c1: int
    hall: bool = False

    @property
    def area_px(self) -> int:
        return (self.r1 - self.r0) * (self.c1 - self.c0)


def _px(metres: float, res: float) -> int:
    return max(1, round(metres / res))


def _corridor_lines(
    rng: np.random.Generator, extent_px: int, spec: FloorSpec, wall_px: int
) -> list[tuple[int, int]]:
    """[start, stop) pixel spans of the corridors across one axis."""
    res = spec.resolution_m
    lo_w, hi_w = spec.corridor_width_m
    lo_s, hi_s = spec.corridor_spacing_m
    spans: list[tuple[int, int]] = []
    min_room = _px(spec.room_side_m[0], res)
    pos = wall_px + min_room + _px(rng.uniform(0.0, lo_s / 2), res)
    while True:
        width = _px(rng.uniform(lo_w, hi_w), res)
        if pos + width + min_room + wall_px > extent_px:
            break
        spans.append((pos, pos + width))
        pos += width + _px(rng.uniform(lo_s, hi_s), res)
    wanted = 2 if extent_px * res >= 20.0 else 1
    if len(spans) < wanted:
        # Too few drawn: evenly spaced ones (two make a loop round the blocks between them).
        width = _px(lo_w, res)
        spans = [
            (
                k * extent_px // (wanted + 1) - width // 2,
                k * extent_px // (wanted + 1) + width - width // 2,
            )
            for k in range(1, wanted + 1)
        ]
    return spans


def _complement(spans: list[tuple[int, int]], lo: int, hi: int) -> list[tuple[int, int]]:
    out: list[tuple[int, int]] = []
    pos = lo
    for a, b in spans:
        if a > pos:
            out.append((pos, a))
        pos = b
    if hi > pos:
        out.append((pos, hi))
    return out


def _split(
    rng: np.random.Generator, room: _Room, min_px: int, max_px: int, out: list[_Room]
) -> None:
    """Binary space partition of a block into rooms with sides in [min_px, ~max_px]."""
    h, w = room.r1 - room.r0, room.c1 - room.c0
    limit = int(rng.integers(min_px + (max_px - min_px) // 3, max_px + 1))
    can_rows, can_cols = h >= 2 * min_px, w >= 2 * min_px
    if (h <= limit and w <= limit) or not (can_rows or can_cols):
        out.append(room)
        return
    along_rows = can_rows and (h >= w or not can_cols)
    if along_rows:
        cut = int(rng.integers(room.r0 + min_px, room.r1 - min_px + 1))
        _split(rng, _Room(room.r0, cut, room.c0, room.c1), min_px, max_px, out)
        _split(rng, _Room(cut, room.r1, room.c0, room.c1), min_px, max_px, out)
    else:
        cut = int(rng.integers(room.c0 + min_px, room.c1 - min_px + 1))
        _split(rng, _Room(room.r0, room.r1, room.c0, cut), min_px, max_px, out)
        _split(rng, _Room(room.r0, room.r1, cut, room.c1), min_px, max_px, out)


@dataclass(frozen=True)
class _DoorSite:
    """A stretch of a room's wall with one neighbour (a room or the corridor) behind it."""

    room: int
    other: int
    side: str  # "s", "n", "w", "e"
    wall: tuple[int, int]  # rows (s/n) or cols (w/e) of the wall, [a, b)
    span: tuple[int, int]  # cols (s/n) or rows (w/e) shared with the neighbour, [a, b)


def _door_sites(
    labels: IntArray, rooms: list[_Room], idx: int, wall_px: int, door_px: int
) -> list[_DoorSite]:
    room = rooms[idx]
    h, w = labels.shape
    sites: list[_DoorSite] = []
    probes = {
        "s": (room.r0 - wall_px - 1, (room.r0 - wall_px, room.r0)),
        "n": (room.r1 + wall_px, (room.r1, room.r1 + wall_px)),
        "w": (room.c0 - wall_px - 1, (room.c0 - wall_px, room.c0)),
        "e": (room.c1 + wall_px, (room.c1, room.c1 + wall_px)),
    }
    for side, (probe, wall) in probes.items():
        if side in "sn":
            if not 0 <= probe < h:
                continue
            line = labels[probe, room.c0 : room.c1]
            offset = room.c0
        else:
            if not 0 <= probe < w:
                continue
            line = labels[room.r0 : room.r1, probe]
            offset = room.r0
        # Runs of one label along the line, a door's width plus a margin each side.
        change = np.flatnonzero(np.diff(line)) + 1
        starts = np.concatenate(([0], change))
        stops = np.concatenate((change, [line.size]))
        for a, b in zip(starts, stops, strict=True):
            other = int(line[a])
            if other == _SOLID or other == idx + 1 or b - a < door_px + 2 * wall_px + 4:
                continue
            sites.append(_DoorSite(idx, other, side, wall, (offset + int(a), offset + int(b))))
    return sites


def _cut_door(
    free: BoolArray,
    keep_clear: BoolArray,
    rng: np.random.Generator,
    site: _DoorSite,
    door_px: int,
    wall_px: int,
    clear_px: int,
) -> None:
    lo = site.span[0] + wall_px + 2
    hi = site.span[1] - wall_px - 2 - door_px
    a = int(rng.integers(lo, hi + 1))
    b = a + door_px
    w0, w1 = site.wall
    if site.side in "sn":
        free[w0:w1, a:b] = True
        keep_clear[max(0, w0 - clear_px) : w1 + clear_px, max(0, a - 2) : b + 2] = True
    else:
        free[a:b, w0:w1] = True
        keep_clear[max(0, a - 2) : b + 2, max(0, w0 - clear_px) : w1 + clear_px] = True


def _place_clutter(
    free: BoolArray,
    keep_clear: BoolArray,
    rng: np.random.Generator,
    room: _Room,
    spec: FloorSpec,
) -> None:
    """Desks and cabinets against the walls, a table in a big room, pillars in a hall."""
    res = spec.resolution_m
    gap = _px(0.7, res)
    taken = np.zeros_like(free)

    def put(r0: int, r1: int, c0: int, c1: int) -> None:
        r0, c0 = max(r0, room.r0), max(c0, room.c0)
        r1, c1 = min(r1, room.r1), min(c1, room.c1)
        if r1 <= r0 or c1 <= c0:
            return
        window = (slice(max(0, r0 - gap), r1 + gap), slice(max(0, c0 - gap), c1 + gap))
        if keep_clear[r0:r1, c0:c1].any() or taken[window].any():
            return
        free[r0:r1, c0:c1] = False
        taken[r0:r1, c0:c1] = True

    h, w = room.r1 - room.r0, room.c1 - room.c0
    if room.hall:
        pitch = _px(rng.uniform(4.0, 6.0), res)
        side = _px(rng.uniform(0.3, 0.5), res)
        for r in range(room.r0 + pitch // 2, room.r1 - side, pitch):
            for c in range(room.c0 + pitch // 2, room.c1 - side, pitch):
                put(r, r + side, c, c + side)
    n_items = int(rng.integers(1, 3 + int(h * w * res * res / 12.0)))
    for _ in range(n_items):
        long_px = _px(rng.uniform(0.6, 1.6), res)
        short_px = _px(rng.uniform(0.4, 0.8), res)
        side_name = "snwe"[int(rng.integers(0, 4))]
        if side_name in "sn":
            if w <= long_px:
                continue
            c0 = int(rng.integers(room.c0, room.c1 - long_px + 1))
            r0 = room.r0 if side_name == "s" else room.r1 - short_px
            put(r0, r0 + short_px, c0, c0 + long_px)
        else:
            if h <= long_px:
                continue
            r0 = int(rng.integers(room.r0, room.r1 - long_px + 1))
            c0 = room.c0 if side_name == "w" else room.c1 - short_px
            put(r0, r0 + long_px, c0, c0 + short_px)
    if h * res >= 5.0 and w * res >= 5.0 and rng.random() < 0.6:
        th, tw = _px(rng.uniform(0.8, 1.6), res), _px(rng.uniform(0.8, 2.0), res)
        rc, cc = (room.r0 + room.r1) // 2, (room.c0 + room.c1) // 2
        put(rc - th // 2, rc - th // 2 + th, cc - tw // 2, cc - tw // 2 + tw)


def generate_floor(spec: FloorSpec) -> Floor:
    """Draw the floor `spec` asks for (deterministic per spec)."""
    rng = np.random.default_rng(spec.seed)
    res = spec.resolution_m
    height_px, width_px = _px(spec.height_m, res), _px(spec.width_m, res)
    wall_px, door_px = _px(spec.wall_m, res), _px(spec.door_m, res)
    min_room, max_room = _px(spec.room_side_m[0], res), _px(spec.room_side_m[1], res)

    cols = _corridor_lines(rng, width_px, spec, wall_px)
    rows = _corridor_lines(rng, height_px, spec, wall_px)
    free = np.zeros((height_px, width_px), dtype=bool)
    labels = np.full((height_px, width_px), _SOLID, dtype=np.int32)
    inner_r, inner_c = (wall_px, height_px - wall_px), (wall_px, width_px - wall_px)
    for a, b in cols:
        free[inner_r[0] : inner_r[1], a:b] = True
    for a, b in rows:
        free[a:b, inner_c[0] : inner_c[1]] = True
    labels[free] = _CORRIDOR

    rooms: list[_Room] = []
    for r0, r1 in _complement(rows, *inner_r):
        for c0, c1 in _complement(cols, *inner_c):
            block = _Room(r0, r1, c0, c1)
            # Interiors keep a wall on every side: [r0 + wall, r1 - wall) after the split.
            if rng.random() < spec.hall_fraction and (r1 - r0) * (c1 - c0) * res * res >= 40.0:
                parts = [_Room(r0, r1, c0, c1, hall=True)]
            else:
                parts = []
                _split(rng, block, min_room, max_room, parts)
            for part in parts:
                interior = _Room(
                    part.r0 + wall_px,
                    part.r1 - (wall_px if part.r1 == r1 else 0),
                    part.c0 + wall_px,
                    part.c1 - (wall_px if part.c1 == c1 else 0),
                    part.hall,
                )
                if (
                    interior.r1 - interior.r0 < 2 * door_px
                    or interior.c1 - interior.c0 < 2 * door_px
                ):
                    continue
                rooms.append(interior)
    for i, room in enumerate(rooms):
        free[room.r0 : room.r1, room.c0 : room.c1] = True
        labels[room.r0 : room.r1, room.c0 : room.c1] = i + 1

    keep_clear = np.zeros_like(free)
    clear_px = _px(1.0, res)
    sites = [_door_sites(labels, rooms, i, wall_px, door_px) for i in range(len(rooms))]
    reached = np.zeros(len(rooms), dtype=bool)
    doors = 0
    for i, room_sites in enumerate(sites):
        corridor = [s for s in room_sites if s.other == _CORRIDOR]
        if not corridor:
            continue
        order = rng.permutation(len(corridor))
        n_doors = 2 if rooms[i].hall or rooms[i].area_px * res * res > 30.0 else 1
        for k in order[:n_doors]:
            _cut_door(free, keep_clear, rng, corridor[int(k)], door_px, wall_px, clear_px)
            doors += 1
        reached[i] = True
    # A random spanning tree over the rooms no corridor door reached.
    while not reached.all():
        options = [
            s
            for i in np.flatnonzero(~reached)
            for s in sites[int(i)]
            if s.other != _CORRIDOR and reached[s.other - 1]
        ]
        if not options:
            break  # the rest have no wall in common with a reached room: dropped below
        site = options[int(rng.integers(0, len(options)))]
        _cut_door(free, keep_clear, rng, site, door_px, wall_px, clear_px)
        doors += 1
        reached[site.room] = True
    for i, room_sites in enumerate(sites):
        for s in room_sites:
            if s.other > i + 1 and rng.random() < spec.extra_door_fraction:
                _cut_door(free, keep_clear, rng, s, door_px, wall_px, clear_px)
                doors += 1
    for i, room in enumerate(rooms):
        if not reached[i]:
            free[room.r0 : room.r1, room.c0 : room.c1] = False
            continue
        _place_clutter(free, keep_clear, rng, room, spec)

    # Start: the corridor crossing nearest the centre.
    crossings = [((a + b) / 2, (c + d) / 2) for a, b in rows for c, d in cols]
    centre = (height_px / 2, width_px / 2)
    start_rc = min(crossings, key=lambda rc: math.hypot(rc[0] - centre[0], rc[1] - centre[1]))
    start_cell = (int(start_rc[0]), int(start_rc[1]))

    # Only what the robot reaches stays free.
    clearance = ndimage.distance_transform_edt(free) * res
    centre_ok = clearance > spec.reach_radius_m
    comp, _ = ndimage.label(centre_ok, structure=np.ones((3, 3), dtype=bool))
    start_label = int(comp[start_cell])
    if start_label == 0:
        raise RuntimeError(f"floor seed {spec.seed}: the start {start_cell} has no clearance")
    reach = comp == start_label
    reach_px = spec.reach_radius_m / res
    dist_to_reach = ndimage.distance_transform_edt(~reach)
    final_free = free & (dist_to_reach <= reach_px + 0.5)
    filled_m2 = float(np.count_nonzero(free & ~final_free)) * res * res
    n_rooms = int(np.count_nonzero(reached))
    return Floor(
        spec=spec,
        occupied=~final_free,
        start_xy_m=((start_cell[1] + 0.5) * res, (start_cell[0] + 0.5) * res),
        rooms=n_rooms,
        doors=doors,
        filled_m2=filled_m2,
        corridors_x_m=tuple((a + b) / 2 * res for a, b in cols),
        corridors_y_m=tuple((a + b) / 2 * res for a, b in rows),
    )


def parse_size(text: str) -> tuple[float, float]:
    """`"60x60"` (metres, width x height) as (60.0, 60.0); ValueError with the reason."""
    parts = text.lower().replace("×", "x").split("x")
    if len(parts) != 2:
        raise ValueError(f"size must be WIDTHxHEIGHT in metres (e.g. 60x60), got {text!r}")
    try:
        width, height = float(parts[0]), float(parts[1])
    except ValueError as exc:
        raise ValueError(f"size must be WIDTHxHEIGHT in metres (e.g. 60x60), got {text!r}") from exc
    if not (math.isfinite(width) and math.isfinite(height)):
        raise ValueError(f"size must be finite, got {text!r}")
    return width, height


def write_floor(floor: Floor, yaml_path: Path) -> Path:
    """Write the floor as a ROS map_server YAML and its PGM beside it; returns the PGM's path."""
    import yaml
    from PIL import Image

    spec = floor.spec
    pgm_path = yaml_path.with_suffix(".pgm")
    pixels = np.where(floor.occupied, OCCUPIED_PIXEL, FREE_PIXEL).astype(np.uint8)
    yaml_path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.flipud(pixels), mode="L").save(pgm_path)
    meta = {
        "image": pgm_path.name,
        "resolution": spec.resolution_m,
        "origin": [0.0, 0.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "mode": "trinary",
        "start_pose": [round(floor.start_xy_m[0], 4), round(floor.start_xy_m[1], 4), 0.0],
    }
    comment = (
        f"# Generated floor: botlab world generate --seed {spec.seed} "
        f"--size {spec.width_m:g}x{spec.height_m:g}\n"
        f"# {floor.rooms} rooms, {floor.doors} doors, {floor.free_area_m2:.0f} m2 free; "
        "start_pose [x m, y m, theta rad] is BotLab's; ROS ignores it.\n"
    )
    yaml_path.write_text(comment + yaml.safe_dump(meta, sort_keys=False))
    return pgm_path
