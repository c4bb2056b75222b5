"""The scripted tour: a collision-free drive that covers a world (for SLAM and planning tests)."""

from __future__ import annotations

import math

import numpy as np

from bot.sim import FakeBot
from bot.sim.physics import clearance_map
from bot.sim.tour import drive_tour, plan_tour
from bot.world import load_world


def test_maze_tour_visits_the_maze_without_touching_a_wall() -> None:
    maze = load_world("maze")
    tour = plan_tour(maze)
    clearance = clearance_map(maze)
    cells = {(round(x, 3), round(y, 3)) for x, y in tour}
    assert len(cells) == 100  # every cell of the 10 × 10 maze
    for x, y in tour:
        row, col = maze.cell_of(x, y)
        assert clearance[row, col] >= 0.1
    bot = FakeBot(maze, seed=0)
    out = drive_tour(bot, tour, 60.0)
    assert bot.collisions == 0
    xy = np.array([(p.x, p.y) for p in out.truth])
    path_m = float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
    assert path_m > 8.0
    assert len(out.scans) == 480
    assert math.isclose(bot.t, 60.0, abs_tol=0.03)
