"""The floor generator: deterministic per seed, every floor connected, loadable as a world."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from bot.floors import FloorSpec, generate_floor, parse_size, write_floor
from bot.world import load_world
from botlab.cli import main as botlab_main

SEEDS = (0, 1, 2, 3, 4, 5, 6, 7)
REACH_M = 0.12


def robot_reach(occupied: np.ndarray, res: float, start_rc: tuple[int, int]) -> np.ndarray:
    """Cells the robot's centre reaches from the start (clearance above the inflation radius)."""
    ok = ndimage.distance_transform_edt(~occupied) * res > REACH_M
    comp, _ = ndimage.label(ok, structure=np.ones((3, 3), dtype=bool))
    assert comp[start_rc] != 0, "the start has no clearance"
    return np.asarray(comp == comp[start_rc])


@pytest.mark.parametrize("seed", SEEDS)
def test_every_floor_is_connected_and_office_like(seed: int) -> None:
    spec = FloorSpec(seed=seed, width_m=30.0, height_m=24.0)
    floor = generate_floor(spec)
    res = spec.resolution_m
    start_rc = (int(floor.start_xy_m[1] / res), int(floor.start_xy_m[0] / res))
    reach = robot_reach(floor.occupied, res, start_rc)
    # Every free cell is within the robot's reach of a centre it can drive to.
    seen_from_reach = ndimage.distance_transform_edt(~reach) <= REACH_M / res + 0.5
    assert not np.any(~floor.occupied & ~seen_from_reach)
    # Rooms, doors, and corridors: rooms need at least one door each.
    assert floor.rooms >= 6
    assert floor.doors >= floor.rooms
    assert len(floor.corridors_x_m) >= 1 and len(floor.corridors_y_m) >= 1
    # The filled-in pockets are slivers, not rooms.
    assert floor.filled_m2 < 0.01 * floor.free_area_m2
    # Solid outer wall: nothing leaves the floor.
    assert floor.occupied[0, :].all() and floor.occupied[-1, :].all()
    assert floor.occupied[:, 0].all() and floor.occupied[:, -1].all()


def test_corridors_form_loops() -> None:
    """The free space surrounds whole blocks of rooms: a loop goes round each such hole."""
    res = 0.05
    for seed in (11, 12, 13):
        floor = generate_floor(FloorSpec(seed=seed, width_m=40.0, height_m=40.0))
        free = ~floor.occupied
        _, n_free = ndimage.label(free)
        assert n_free == 1
        holes, n_holes = ndimage.label(ndimage.binary_fill_holes(free) & ~free)
        extents_m = [
            max(sl[0].stop - sl[0].start, sl[1].stop - sl[1].start) * res
            for sl in ndimage.find_objects(holes)
        ]
        # Clutter makes small holes (at most 2 m across); walls 3 m or more across that the free
        # space goes all round are a room or a block of rooms with a loop round it.
        assert n_holes > 0 and max(extents_m) >= 3.0, seed


def test_same_seed_same_floor_other_seed_other_floor() -> None:
    a = generate_floor(FloorSpec(seed=5, width_m=24.0, height_m=24.0))
    b = generate_floor(FloorSpec(seed=5, width_m=24.0, height_m=24.0))
    c = generate_floor(FloorSpec(seed=6, width_m=24.0, height_m=24.0))
    assert np.array_equal(a.occupied, b.occupied)
    assert a.start_xy_m == b.start_xy_m
    assert not np.array_equal(a.occupied, c.occupied)


def test_sixty_metre_floor_is_the_asked_size() -> None:
    floor = generate_floor(FloorSpec(seed=2))
    assert floor.occupied.shape == (1200, 1200)
    assert floor.rooms >= 40
    assert 1500.0 < floor.free_area_m2 < 3600.0


def test_cli_writes_a_world_the_sim_loads(tmp_path: Path) -> None:
    out = tmp_path / "f.yaml"
    assert (
        botlab_main(["world", "generate", "--seed", "3", "--size", "20x16", "--out", str(out)]) == 0
    )
    world = load_world(out)
    floor = generate_floor(FloorSpec(seed=3, width_m=20.0, height_m=16.0))
    assert np.array_equal(world.occupied, floor.occupied)
    assert world.resolution_m == pytest.approx(0.05)
    assert not world.is_occupied_xy(world.start.x, world.start.y)
    assert (out.parent / "f.pgm").is_file()
    # Written again: the same bytes.
    first = (tmp_path / "f.pgm").read_bytes()
    write_floor(floor, tmp_path / "g.yaml")
    assert (tmp_path / "g.pgm").read_bytes() == first


@pytest.mark.parametrize("size", ["5x5", "60", "axb", "500x60", "nanx60"])
def test_bad_sizes_are_refused(size: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert botlab_main(["world", "generate", "--size", size]) == 2
    err = capsys.readouterr().err
    assert err.startswith("botlab world generate: ") and ("size" in err or "side" in err)


def test_parse_size() -> None:
    assert parse_size("60x40") == (60.0, 40.0)
    with pytest.raises(ValueError, match="WIDTHxHEIGHT"):
        parse_size("60")
