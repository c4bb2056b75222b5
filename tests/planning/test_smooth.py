"""Corner rounding (`server.planning.smooth.round_corners`) and the node's rounded paths."""

from __future__ import annotations

import itertools
import math

import numpy as np

from botlab.types import OccupancyGrid, Pose2D
from server.planning.astar import _line_meets, path_is_clear, plan
from server.planning.config import PlannerConfig
from server.planning.cspace import CSpace, compute_cspace
from server.planning.frames import grid_to_world, world_to_cells
from server.planning.session import PlannerSession
from server.planning.smooth import round_corners

CELL_M = 0.02
CFG = PlannerConfig(inflation_radius_m=0.12)


def l_corridor(width_m: float = 0.45) -> OccupancyGrid:
    """An L of corridors `width_m` wide: east along the bottom, then north (a maze corner)."""
    n = 100
    cells = np.full((n, n), 127, dtype=np.int8)
    w = round(width_m / CELL_M)
    cells[5 : 5 + w, 5 : n - 5] = -127  # the bottom leg, to the east
    cells[5 : n - 5, n - 5 - w : n - 5] = -127  # the right leg, up
    return OccupancyGrid(cells, 0.0, 0.0, CELL_M)


def turns_rad(xy: np.ndarray) -> list[float]:
    heads = [math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in itertools.pairwise(xy)]
    return [abs(math.remainder(b - a, math.tau)) for a, b in itertools.pairwise(heads)]


def corner_path(space: CSpace) -> np.ndarray:
    start, goal = grid_to_world(space, 16, 10), grid_to_world(space, 90, 84)
    return plan(space, start, goal, CFG).waypoints_xy_m


def test_a_maze_corner_becomes_gentle_bends_in_free_space() -> None:
    space = compute_cspace(l_corridor(), CFG)
    xy = corner_path(space)
    assert max(turns_rad(xy)) >= math.radians(44.0)  # the planner's corner: 45° steps or more
    out = round_corners(space, xy)
    assert np.array_equal(out[0], xy[0]) and np.array_equal(out[-1], xy[-1])
    assert path_is_clear(space, world_to_cells(space, out))
    assert max(turns_rad(out)) <= math.radians(25.0)
    length = lambda p: float(np.sum(np.hypot(*np.diff(p, axis=0).T)))  # noqa: E731
    assert length(out) < length(xy)
    # the cut stays near the corner: every point within 0.2 m of the planned polyline
    for p in out:
        assert min(_to_segment(p, a, b) for a, b in itertools.pairwise(xy)) < 0.2


def open_space(n: int = 60) -> CSpace:
    """A C-space with nothing blocked or unknown (edit its arrays)."""
    zeros = np.zeros((n, n), dtype=np.float32)
    return CSpace(
        blocked=np.zeros((n, n), dtype=bool),
        penalty=zeros,
        clearance_m=zeros + 1.0,
        unknown=np.zeros((n, n), dtype=bool),
        origin_x_m=0.0,
        origin_y_m=0.0,
        cell_size_m=CELL_M,
        occupied_threshold=8,
    )


def cells_xy(space: CSpace, cells: list[tuple[int, int]]) -> np.ndarray:
    return np.array([grid_to_world(space, r, c) for r, c in cells])


def test_a_corner_hard_by_a_wall_is_left_as_planned() -> None:
    space = open_space()
    xy = cells_xy(space, [(10, 5), (10, 40), (50, 40)])
    assert len(round_corners(space, xy)) > len(xy)  # in the open: cut
    space.blocked[11:20, 31:40] = True  # blocked right inside the bend
    assert path_is_clear(space, world_to_cells(space, xy))
    assert np.array_equal(round_corners(space, xy), xy)


def test_the_way_into_unknown_space_is_not_cut() -> None:
    space = open_space()
    space.unknown[:, 40:] = True
    into = cells_xy(space, [(10, 5), (10, 38), (40, 58)])  # turns at the frontier, known
    out = round_corners(space, into)
    cells = world_to_cells(space, out)
    # cut only where it stays in known space: the path still enters the unknown along its
    # last leg, as planned (out[-2] lies on it, in known space)
    for (r0, c0), (r1, c1) in itertools.pairwise(cells[:-1]):
        assert not _line_meets(space.unknown, int(r0), int(c0), int(r1), int(c1))
    assert not space.unknown[cells[-2, 0], cells[-2, 1]]
    assert _to_segment(out[-2], into[1], into[2]) < 1e-9
    assert len(out) < len(round_corners(open_space(), into))  # cut less than in the open
    inside = cells_xy(space, [(10, 5), (10, 48), (40, 58)])  # a corner in unknown space
    out = round_corners(space, inside)
    assert len(out) > len(inside)
    assert path_is_clear(space, world_to_cells(space, out))


def test_the_node_publishes_the_rounded_path_and_off_means_as_planned() -> None:
    grid = l_corridor()
    start, goal = Pose2D(0.21, 0.32, 0.0, 1.0), Pose2D(1.68, 1.8, math.pi / 2, 1.0)
    paths = {}
    for cut in (0.15, 0.0):
        session = PlannerSession(PlannerConfig(inflation_radius_m=0.12, corner_cut_m=cut))
        session.on_slam_pose(start, 1.0)
        session.set_map(grid, 1.0)
        out = session.on_request(goal, 1.0)
        paths[cut] = np.array([(p.x, p.y) for p in out.path])
        assert session.space is not None
        assert path_is_clear(session.space, world_to_cells(session.space, paths[cut]))
        assert out.status.path_length_m > 0
    assert max(turns_rad(paths[0.15])) <= math.radians(25.0) < max(turns_rad(paths[0.0]))


def _to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.hypot(*(p - (a + t * ab))))
