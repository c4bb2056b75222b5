"""End to end, headless: the fake bot in a world it has never seen, SLAM + planner + guidance
(+ explorer), judged by ground truth (TRUE_POSE) and the sim's collision count.

The crossings run in lockstep (`server.lockstep`: the sim and the nodes stepped together on
sim time, in this process), so their outcome does not depend on the machine's load or on a
second test worker; a run of the maze in another process beside a CPU hog must give the same
trajectory to 1 µm. One crossing runs on the real-time path: separate processes over LCM
(`botlab sim --speed 1`, `botlab node ...`, on this test's own URL) and the wall clock.

The runs are `bench/maze.py`'s; their logs go to artifacts/autonomy-*/.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from maze_bench import maze_bench, report

from botlab.types import Pose2D

ROOT = Path(__file__).resolve().parents[2]
SPEED = 2.0
"""Sim speed-up of the exploration run (`make bench`): the nodes keep up on 2 shared cores."""
REAL_TIME_GOAL = (3.5, 3.5)
"""The real-time crossing's goal in the yard, m (from its start at (1, 1))."""


LOCKSTEP_RUN = """
import pathlib, sys
sys.path.insert(0, {bench!r})
import maze
logs = pathlib.Path({logs!r})
print(maze.drive_to_goal_lockstep("maze", budget_sim_s=300.0, log_dir=logs).line())
"""


@pytest.fixture(scope="module")
def lockstep_runs() -> Iterator[dict[str, Any]]:
    """The lockstep crossings by world, each run once for the module's tests."""
    yield {}


def _lockstep(runs: dict[str, Any], world: str, artifacts_dir: Path) -> Any:
    if world not in runs:
        log_dir = artifacts_dir / f"autonomy-lockstep-{world}"
        log_dir.mkdir(exist_ok=True)
        bench = maze_bench()
        runs[world] = bench.drive_to_goal_lockstep(world, budget_sim_s=300.0, log_dir=log_dir)
    return runs[world]


@pytest.mark.slow
@pytest.mark.timeout(420)
@pytest.mark.parametrize("world", ["maze", "yard"])
def test_goal_across_an_unknown_world_is_reached_without_collisions(
    world: str, lockstep_runs: dict[str, Any], artifacts_dir: Path
) -> None:
    result = _lockstep(lockstep_runs, world, artifacts_dir)
    print(report(result))
    assert result.outcome == "reached", report(result)
    assert result.error_m <= 0.10, report(result)
    assert result.collisions == 0, report(result)


@pytest.mark.slow
@pytest.mark.timeout(420)
def test_the_maze_crossing_in_lockstep_is_the_same_to_1_um_beside_a_cpu_hog(
    lockstep_runs: dict[str, Any], artifacts_dir: Path
) -> None:
    """The same crossing in another process, with a busy loop beside it on this 2-core
    machine (and this process's run before it): the same true trajectory, step for step."""
    here = _lockstep(lockstep_runs, "maze", artifacts_dir)
    logs = artifacts_dir / "autonomy-lockstep-maze-loaded"
    logs.mkdir(exist_ok=True)
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        script = LOCKSTEP_RUN.format(bench=str(ROOT / "bench"), logs=str(logs))
        done = subprocess.run(
            [sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=400
        )
    finally:
        hog.kill()
        hog.wait()
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    mine = np.load(here.logs / "trace.npz")["truth"]
    theirs = np.load(logs / "trace.npz")["truth"]
    assert mine.shape == theirs.shape and len(mine) > 1000, (mine.shape, theirs.shape)
    np.testing.assert_array_equal(mine[:, 0], theirs[:, 0])  # the same stamps
    assert np.abs(mine[:, 1:3] - theirs[:, 1:3]).max() <= 1e-6, "positions differ by > 1 µm"
    assert np.abs(mine[:, 3] - theirs[:, 3]).max() <= 1e-6, "headings differ"
    end = here.final_pose
    assert isinstance(end, Pose2D) and abs(end.x - theirs[-1, 1]) <= 1e-6


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_crossing_in_real_time_on_separate_processes(lcm_url: str, artifacts_dir: Path) -> None:
    """The real-time path: `botlab sim --speed 1` and the nodes as processes over LCM, on the
    wall clock; a shorter crossing of the yard (3.5 m, among trees)."""
    bench = maze_bench()
    log_dir = artifacts_dir / "autonomy-yard-real-time"
    log_dir.mkdir(exist_ok=True)
    goal = Pose2D(REAL_TIME_GOAL[0], REAL_TIME_GOAL[1], 0.0)
    result = bench.drive_to_goal(
        "yard", goal=goal, speed=1.0, budget_sim_s=120.0, log_dir=log_dir, url=lcm_url
    )
    print(report(result))
    assert result.outcome == "reached", report(result)
    assert result.error_m <= 0.10, report(result)
    assert result.collisions == 0, report(result)


@pytest.mark.long  # two minutes: `make bench` runs it (`pytest -m long`)
@pytest.mark.timeout(900)
def test_exploration_maps_the_maze_and_returns_home(lcm_url: str, artifacts_dir: Path) -> None:
    bench = maze_bench()
    log_dir = artifacts_dir / "autonomy-explore-maze"
    log_dir.mkdir(exist_ok=True)
    result = bench.explore("maze", speed=SPEED, budget_sim_s=900.0, log_dir=log_dir, url=lcm_url)
    print(report(result))
    assert result.outcome == "completed", report(result)
    assert result.coverage >= 0.95, report(result)
    assert result.home_error_m <= 0.15, report(result)
    assert result.collisions == 0, report(result)
