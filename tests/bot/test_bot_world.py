"""Worlds: the ROS map_server loader and the shipped worlds."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from bot.sim.physics import clearance_map
from bot.world import WORLD_NAMES, World, WorldError, load_world

ROBOT_RADIUS_M = 0.055


def write_map(
    tmp_path: Path,
    pixels_top_row_first: np.ndarray,
    *,
    suffix: str = "pgm",
    negate: int = 0,
    extra: str = "",
    mode: str = "L",
) -> Path:
    image = tmp_path / f"map.{suffix}"
    Image.fromarray(pixels_top_row_first.astype(np.uint8), mode=mode).save(image)
    yaml_path = tmp_path / "map.yaml"
    yaml_path.write_text(
        f"image: {image.name}\nresolution: 0.1\norigin: [-1.0, 2.0, 0.0]\nnegate: {negate}\n"
        f"occupied_thresh: 0.65\nfree_thresh: 0.196\n{extra}"
    )
    return yaml_path


def sample_pixels() -> np.ndarray:
    """4 rows × 5 cols, top row first: top-left occupied, bottom-right unknown, rest free."""
    px = np.full((4, 5), 254, dtype=np.uint8)
    px[0, 0] = 0
    px[3, 4] = 205
    return px


@pytest.mark.parametrize("suffix", ["pgm", "png"])
def test_loader_reads_a_ros_map(tmp_path: Path, suffix: str) -> None:
    world = load_world(write_map(tmp_path, sample_pixels(), suffix=suffix))
    assert world.occupied.shape == (4, 5)
    assert world.resolution_m == 0.1
    assert (world.origin_x_m, world.origin_y_m) == (-1.0, 2.0)
    # Image top row = highest y: the top-left pixel is row 3 (lowest y first).
    assert world.occupied[3, 0]
    assert world.is_occupied_xy(-0.95, 2.35)
    assert not world.is_occupied_xy(-0.85, 2.35)
    # Unknown cells are solid in the sim, and flagged.
    assert world.occupied[0, 4] and world.unknown[0, 4]
    assert world.is_occupied_xy(-0.55, 2.05)
    assert world.occupied.sum() == 2
    assert world.free_area_m2() == pytest.approx(18 * 0.01)


def test_outside_the_map_is_solid(tmp_path: Path) -> None:
    world = load_world(write_map(tmp_path, sample_pixels()))
    assert world.is_occupied_xy(-1.05, 2.15)
    assert world.is_occupied_xy(0.0, 10.0)


def test_negate_flips_the_meaning_of_pixels(tmp_path: Path) -> None:
    px = 255 - sample_pixels()  # with negate 1, white (255) is occupied
    px[3, 4] = 40  # with negate p = 40/255 = 0.16 < free_thresh: free
    world = load_world(write_map(tmp_path, px, negate=1))
    assert world.occupied[3, 0]
    assert not world.occupied[1, 1]
    assert world.occupied.sum() == 1


def test_thresholds_make_grey_unknown(tmp_path: Path) -> None:
    px = np.array([[0, 100, 128, 200, 230, 254]], dtype=np.uint8)
    # p = (255 - v)/255: 1.0 occ, 0.61 unknown, 0.50 unknown, 0.22 unknown, 0.10 free, 0.004 free
    world = load_world(write_map(tmp_path, px))
    assert world.occupied[0].tolist() == [True, True, True, True, False, False]
    assert world.unknown[0].tolist() == [False, True, True, True, False, False]


def test_colour_png_with_alpha(tmp_path: Path) -> None:
    px = np.full((2, 2, 4), 255, dtype=np.uint8)
    px[0, 0, :3] = 0  # black: occupied
    px[1, 1, 3] = 0  # transparent: unknown
    world = load_world(write_map(tmp_path, px, suffix="png", mode="RGBA"))
    assert world.occupied[1, 0]  # top-left pixel
    assert world.unknown[0, 1]
    assert not world.occupied[0, 0] and not world.occupied[1, 1]


def test_start_pose_key_and_default(tmp_path: Path) -> None:
    world = load_world(write_map(tmp_path, sample_pixels(), extra="start_pose: [0.0, 2.5, 1.5]\n"))
    assert (world.start.x, world.start.y, world.start.theta) == (0.0, 2.5, 1.5)
    px = np.full((40, 40), 254, dtype=np.uint8)
    default = load_world(write_map(tmp_path, px))
    assert not default.is_occupied_xy(default.start.x, default.start.y)
    assert default.start.x == pytest.approx(-1.0 + 2.0, abs=0.1)  # near the centre


def test_to_occupancy_grid_uses_the_mbot_convention(tmp_path: Path) -> None:
    grid = load_world(write_map(tmp_path, sample_pixels())).to_occupancy_grid(t=3.0)
    assert grid.cells.dtype == np.int8
    assert grid.cells[3, 0] == 127
    assert grid.cells[0, 4] == 0
    assert grid.cells[1, 1] == -127
    assert (grid.origin_x_m, grid.origin_y_m, grid.cell_size_m, grid.t) == (-1.0, 2.0, 0.1, 3.0)


@pytest.mark.parametrize(
    ("yaml_text", "message"),
    [
        ("resolution: 0.1\n", "image"),
        ("image: nothere.pgm\nresolution: 0.1\n", "cannot read map image"),
        ("image: map.pgm\nresolution: -1\n", "resolution"),
        ("image: map.pgm\nresolution: 0.1\norigin: [0, 0, 0.5]\n", "rotated"),
        ("image: map.pgm\nresolution: 0.1\nmode: fancy\n", "mode"),
        ("- just\n- a list\n", "mapping"),
    ],
)
def test_bad_maps_give_clear_errors(tmp_path: Path, yaml_text: str, message: str) -> None:
    write_map(tmp_path, sample_pixels())
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml_text)
    with pytest.raises(WorldError, match=message):
        load_world(bad)


def test_unknown_world_name() -> None:
    with pytest.raises(WorldError, match="maze"):
        load_world("no-such-world")


@pytest.mark.parametrize("name", WORLD_NAMES)
def test_shipped_worlds_start_free_with_room(name: str) -> None:
    world = load_world(name)
    clearance = clearance_map(world)
    row, col = world.cell_of(world.start.x, world.start.y)
    assert clearance[row, col] > ROBOT_RADIUS_M


def components(world: World) -> tuple[np.ndarray, int]:
    labels, n = ndimage.label(world.occupied & ~world.unknown)
    return labels, n


def test_maze_is_big_enough_with_corridors_a_few_robots_wide() -> None:
    maze = load_world("maze")
    width_m, height_m = maze.size_m
    assert width_m >= 4.0 and height_m >= 4.0
    # Corridors: free cells as far as 0.2 m from any wall (0.4 m wide) exist all over the maze.
    clearance = clearance_map(maze)
    free = ~maze.occupied
    assert np.mean(clearance[free] >= 0.18) > 0.1
    # All of it is one connected free space the robot fits through.
    reachable, _ = ndimage.label(clearance >= ROBOT_RADIUS_M)
    row, col = maze.cell_of(maze.start.x, maze.start.y)
    fits = reachable == reachable[row, col]
    assert (
        fits.sum() * maze.resolution_m**2
        > 0.8 * (clearance >= ROBOT_RADIUS_M).sum() * maze.resolution_m**2
    )


def test_yard_has_round_trunks_of_several_sizes_inside_a_fence() -> None:
    yard = load_world("yard")
    labels, n = components(yard)
    areas = ndimage.sum_labels(np.ones_like(labels), labels, range(1, n + 1))
    fence = int(np.argmax(areas)) + 1
    # The fence closes the yard: its label runs along all four edges.
    assert (labels[0, :] == fence).all() and (labels[:, 0] == fence).all()
    trunks = [i for i in range(1, n + 1) if i != fence]
    assert len(trunks) >= 10
    radii = []
    for i in trunks:
        rows, cols = np.nonzero(labels == i)
        extent = max(np.ptp(rows), np.ptp(cols)) + 1
        if extent >= 10:  # big enough to tell a disc from a square
            assert len(rows) / extent**2 == pytest.approx(math.pi / 4, abs=0.1)
        radii.append(extent * yard.resolution_m / 2)
    assert max(radii) > 3 * min(radii)


def test_square_has_room_for_the_calibration_square() -> None:
    world = load_world("square")
    clearance = clearance_map(world)
    s = world.start
    for dx, dy in ((0, 0), (1, 0), (1, 1), (0, 1), (0.5, 0.5)):
        row, col = world.cell_of(s.x + dx, s.y + dy)
        assert clearance[row, col] > 0.3


def test_empty_is_empty_within_lidar_range() -> None:
    world = load_world("empty")
    clearance = clearance_map(world)
    row, col = world.cell_of(world.start.x, world.start.y)
    assert clearance[row, col] > 6.0
    assert not world.occupied.any()


def test_shipped_worlds_are_what_make_worlds_makes(tmp_path: Path) -> None:
    import importlib.util

    from bot.world import WORLDS_DIR

    spec = importlib.util.spec_from_file_location("make_worlds", WORLDS_DIR / "make_worlds.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main(tmp_path)
    for name in WORLD_NAMES:
        for suffix in ("yaml", "pgm"):
            made = (tmp_path / f"{name}.{suffix}").read_bytes()
            assert made == (WORLDS_DIR / f"{name}.{suffix}").read_bytes(), f"{name}.{suffix} stale"
