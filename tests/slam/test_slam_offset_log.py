"""Any log, no options: a CARMEN log whose odometry sits 500 m off and turned gives the same
result as the same log without the offset (the map frame starts at the first pose)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from bot.sim import FakeBot
from bot.sim.office_drive import fan_ranges
from bot.world import load_world
from botlab.cli import main
from botlab.types import Pose2D
from server.eval.route import RouteFollower, plan_route
from server.slam.logs import carmen_flaser_line, carmen_odom_line
from server.slam.mapio import read_map, read_tum

OFFSET = Pose2D(500.0, -300.0, 2.0)
BEAMS = 361  # over 180°: 0.5° steps


def write_carmen_logs(
    directory: Path, duration_s: float = 25.0, world_name: str = "maze"
) -> tuple[Path, Path]:
    """The fake bot driving a world as a CARMEN log (FLASER at 5 Hz, ODOM at 10 Hz), and the
    same log with its odometry moved by OFFSET. FLASER poses are the odometry too. Poses are
    written to 1e-9 (rotated by 2 rad, 6 decimals would round the two logs differently)."""
    world = load_world(world_name)
    bot = FakeBot(world, seed=5)
    follower = RouteFollower(plan_route(world, world.start, length_m=8.0, seed=5))
    rng = np.random.default_rng(5)
    plain: list[str] = []
    moved: list[str] = []
    next_odom = next_scan = 0.0
    while bot.t < duration_s:
        bot.command_velocity(*follower.command(bot.true_pose))
        bot.advance(0.02)
        odom = dataclasses.replace(bot.odometry_pose, t=bot.t)
        poses = ((plain, odom), (moved, dataclasses.replace(OFFSET.compose(odom), t=bot.t)))
        if bot.t >= next_odom:
            for lines, pose in poses:
                lines.append(carmen_odom_line(pose, decimals=9))
            next_odom += 0.1
        if bot.t >= next_scan:
            ranges = fan_ranges(world, bot.true_pose, beams=BEAMS, max_range_m=8.0, rng=rng)
            for lines, pose in poses:
                lines.append(carmen_flaser_line(ranges, pose, decimals=9))
            next_scan += 0.2
    paths = directory / "plain.log", directory / "offset.log"
    for path, lines in zip(paths, (plain, moved), strict=True):
        path.write_text("\n".join(lines) + "\n")
    return paths


@pytest.mark.slow
def test_an_offset_log_gives_the_same_result_as_without(tmp_path: Path) -> None:
    plain, offset = write_carmen_logs(tmp_path)
    out = {}
    for name, log in (("plain", plain), ("offset", offset)):
        out[name] = tmp_path / name
        assert main(["slam", "run", str(log), "--out", str(out[name]), "--no-progress"]) == 0
    a, b = (read_tum(out[n] / "trajectory.tum") for n in ("plain", "offset"))
    assert len(a) == len(b) > 100
    assert a[0].x == pytest.approx(0.0) and b[0].x == pytest.approx(0.0)
    assert max(math.hypot(p.x - q.x, p.y - q.y) for p, q in zip(a, b, strict=True)) < 0.001
    assert (
        max(abs(math.remainder(p.theta - q.theta, math.tau)) for p, q in zip(a, b, strict=True))
        < 0.005
    )
    # The map moved with the robot: the same picture in both.
    ga, gb = (read_map(out[n] / "map.yaml") for n in ("plain", "offset"))
    assert ga.cells.shape == gb.cells.shape
    assert np.mean(np.abs(ga.cells.astype(int) - gb.cells.astype(int)) <= 2) > 0.99
    # And frame.yaml says where the map frame lies in each log's frame.
    frames = {n: yaml.safe_load((out[n] / "frame.yaml").read_text()) for n in out}
    first_plain = Pose2D(*frames["plain"]["map_frame_in_log_frame"])
    first_offset = Pose2D(*frames["offset"]["map_frame_in_log_frame"])
    expected = OFFSET.compose(first_plain)
    assert first_offset.x == pytest.approx(expected.x, abs=1e-4)
    assert first_offset.y == pytest.approx(expected.y, abs=1e-4)
    assert math.remainder(first_offset.theta - expected.theta, math.tau) == pytest.approx(
        0, abs=1e-5
    )
