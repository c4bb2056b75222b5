"""End to end, headless: the fake bot in a world it has never seen, SLAM + planner + guidance
(+ explorer) as separate processes over LCM (`botlab sim --speed K`, `botlab node ...`, all on
this test's own URL), judged by ground truth (TRUE_POSE) and the sim's collision count.

The runs are `bench/maze.py`'s; their logs go to artifacts/autonomy-*/.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]
SPEED = 2.0
"""Sim speed-up: fast, but the nodes (and SLAM above all) keep up on 2 shared cores."""


def _bench() -> ModuleType:
    name = "bench_maze"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "bench" / "maze.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _report(result: object) -> str:
    return f"{result.line()}; logs in {result.logs}"  # type: ignore[attr-defined]


@pytest.mark.slow
@pytest.mark.timeout(420)
@pytest.mark.parametrize("world", ["maze", "yard"])
def test_goal_across_an_unknown_world_is_reached_without_collisions(
    world: str, lcm_url: str, artifacts_dir: Path
) -> None:
    bench = _bench()
    log_dir = artifacts_dir / f"autonomy-{world}"
    log_dir.mkdir(exist_ok=True)
    result = bench.drive_to_goal(
        world, speed=SPEED, budget_sim_s=300.0, log_dir=log_dir, url=lcm_url
    )
    print(_report(result))
    assert result.outcome == "reached", _report(result)
    assert result.error_m <= 0.10, _report(result)
    assert result.collisions == 0, _report(result)


@pytest.mark.long  # two minutes: `make bench` runs it (`pytest -m long`)
@pytest.mark.timeout(900)
def test_exploration_maps_the_maze_and_returns_home(lcm_url: str, artifacts_dir: Path) -> None:
    bench = _bench()
    log_dir = artifacts_dir / "autonomy-explore-maze"
    log_dir.mkdir(exist_ok=True)
    result = bench.explore("maze", speed=SPEED, budget_sim_s=900.0, log_dir=log_dir, url=lcm_url)
    print(_report(result))
    assert result.outcome == "completed", _report(result)
    assert result.coverage >= 0.95, _report(result)
    assert result.home_error_m <= 0.15, _report(result)
    assert result.collisions == 0, _report(result)
