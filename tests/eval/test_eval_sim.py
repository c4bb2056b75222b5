"""The scripted fake-bot drive with SLAM, and `botlab eval` on it and on a recorded LCM log."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from bot.sim import FakeBot
from bot.world import load_world
from botlab.cli import main
from botlab.codec import pose_to_lcm, scan_to_lcm
from server.eval.metrics import ate
from server.eval.route import RouteFollower, plan_route
from server.eval.sim import run_sim


def test_route_stays_in_free_space_and_is_long_enough() -> None:
    world = load_world("maze")
    route = plan_route(world, world.start, length_m=10.0, seed=4)
    assert (
        sum(((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2) ** 0.5 for a, b in itertools.pairwise(route))
        >= 10.0
    )
    assert not any(world.is_occupied_xy(x, y) for x, y in route)


def test_slam_beats_odometry_on_a_short_maze_drive() -> None:
    result = run_sim(load_world("maze"), duration_s=30.0, seed=2)
    assert len(result.slam) >= 30 * 7 and result.collisions == 0
    slam, odom = ate(result.slam, result.truth), ate(result.odometry, result.truth)
    assert slam.rmse_m < 0.025
    assert slam.rmse_m < odom.rmse_m
    assert result.grid is not None and (result.grid.cells > 50).sum() > 500


def test_eval_sim_prints_ate_and_writes_the_plot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "eval"
    assert main(["eval", "sim", "--duration", "10", "--seed", "1", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "SLAM      ATE (no alignment) RMSE" in text and "odometry  ATE" in text
    assert "relations" in text
    for name in ("trajectories.png", "map.yaml", "slam.tum", "truth.tum", "relations.txt"):
        assert (out / name).stat().st_size > 0
    assert (
        main(
            ["eval", "relations", str(out / "slam.tum"), "--relations", str(out / "relations.txt")]
        )
        == 0
    )
    assert "trans" in capsys.readouterr().out


def test_eval_log_runs_slam_on_a_recorded_lcm_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import lcm

    world = load_world("maze")
    bot = FakeBot(world, seed=3)
    follower = RouteFollower(plan_route(world, world.start, length_m=3.0, seed=3))
    path = tmp_path / "run.lcm"
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for _ in range(500):  # 10 s
        bot.command_velocity(*follower.command(bot.true_pose))
        out = bot.advance(0.02)
        for odom, truth in zip(out.odometry, out.truth, strict=True):
            log.write_event(int(odom.t * 1e6), "MBOT_ODOMETRY", pose_to_lcm(odom).encode())
            log.write_event(int(truth.t * 1e6), "TRUE_POSE", pose_to_lcm(truth).encode())
        for scan in out.scans:
            log.write_event(int(scan.t * 1e6), "LIDAR", scan_to_lcm(scan).encode())
    log.close()
    assert main(["eval", "log", str(path)]) == 0
    text = capsys.readouterr().out
    slam_mm = float(text.split("SLAM      ATE (no alignment) RMSE ")[1].split(" mm")[0])
    assert slam_mm < 25.0


def test_eval_on_a_short_office_drive(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["eval", "sim", "--world", "office", "--drive", "figure-eights", "--duration", "30"]
    assert main(args) == 0
    text = capsys.readouterr().out
    slam_mm = float(text.split("SLAM      ATE (no alignment) RMSE ")[1].split(" mm")[0])
    odom_mm = float(text.split("odometry  ATE (no alignment) RMSE ")[1].split(" mm")[0])
    assert slam_mm < 60.0 and slam_mm < odom_mm / 3
    assert "loop relations: none" in text  # 30 s pass no place twice
    share = float(text.split("map       walls: ")[1].split(" %")[0])
    assert share > 30.0
