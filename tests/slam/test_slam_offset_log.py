"""Any log, no options: a CARMEN log whose odometry sits 500 m off and turned gives the same
result as the same log without the offset (the map frame starts at the first pose)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from bot.sim import FakeBot
from bot.sim.raycast import cast_rays
from bot.world import load_world
from botlab.cli import main
from botlab.types import Pose2D
from server.eval.route import RouteFollower, plan_route
from server.slam.mapio import read_map, read_tum

OFFSET = Pose2D(500.0, -300.0, 2.0)
BEAMS = 361  # over 180°: 0.5° steps


def write_carmen_logs(
    directory: Path, duration_s: float = 25.0, world_name: str = "maze"
) -> tuple[Path, Path]:
    """The fake bot driving the maze as a CARMEN log (FLASER at 5 Hz, ODOM at 10 Hz), and the
    same log with its odometry moved by OFFSET. FLASER poses are the odometry too."""
    world = load_world(world_name)
    bot = FakeBot(world, seed=5)
    follower = RouteFollower(plan_route(world, world.start, length_m=8.0, seed=5))
    solid = np.ascontiguousarray(world.occupied, dtype=np.uint8)
    angles = np.linspace(-math.pi / 2, math.pi / 2, BEAMS)
    rng = np.random.default_rng(5)
    plain: list[str] = []
    moved: list[str] = []
    next_odom = next_scan = 0.0
    while bot.t < duration_s:
        bot.command_velocity(*follower.command(bot.true_pose))
        bot.advance(0.02)
        t, odom = bot.t, bot.odometry_pose
        for lines, pose in ((plain, odom), (moved, OFFSET.compose(odom))):
            if t >= next_odom:
                lines.append(
                    f"ODOM {pose.x:.9f} {pose.y:.9f} {pose.theta:.9f} 0 0 0 {t:.6f} h {t:.6f}"
                )
        next_odom += 0.1 if t >= next_odom else 0.0
        if t >= next_scan:
            true = bot.true_pose
            ranges = cast_rays(
                solid,
                world.origin_x_m,
                world.origin_y_m,
                world.resolution_m,
                np.full(BEAMS, true.x),
                np.full(BEAMS, true.y),
                angles + true.theta,
                8.0,
            )
            ranges = np.where(np.isfinite(ranges), ranges + rng.normal(0, 0.005, BEAMS), 81.9)
            text = " ".join(f"{r:.3f}" for r in ranges)
            for lines, pose in ((plain, odom), (moved, OFFSET.compose(odom))):
                p = f"{pose.x:.9f} {pose.y:.9f} {pose.theta:.9f}"
                lines.append(f"FLASER {BEAMS} {text} {p} {p} {t:.6f} h {t:.6f}")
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
