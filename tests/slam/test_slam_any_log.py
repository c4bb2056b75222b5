"""Any log, really: a CARMEN log whose clock cannot order anything is read in line order, a log
without usable odometry is mapped by scan matching with a constant-velocity motion model, and a
run that matched almost nothing fails with a clear message instead of writing the odometry."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from pathlib import Path
from typing import Literal

import numpy as np
import pytest

from bot.sim import FakeBot
from bot.sim.office_drive import fan_ranges
from bot.world import load_world
from botlab.cli import main
from botlab.types import Pose2D
from server.eval.metrics import ate
from server.eval.route import RouteFollower, plan_route
from server.slam.backend import run_log
from server.slam.logs import carmen_flaser_line, carmen_odom_line, read_log
from server.slam.mapio import read_map, read_tum

BEAMS = 361
Odometry = Literal["wheels", "repeat"]


def write_log(
    path: Path,
    *,
    stamps: Literal["true", "zero"] = "true",
    odometry: Odometry = "wheels",
    duration_s: float = 20.0,
    scan_period_s: float = 0.2,
) -> list[Pose2D]:
    """The fake bot driving the maze as a CARMEN log, FLASER at 5 Hz; returns the true poses
    at the scans.

    With `odometry="wheels"` ODOM lines carry its wheel odometry at 10 Hz and right before
    each scan, and FLASER lines the same odometry; with `"repeat"` FLASER lines carry the
    true pose and the only ODOM lines repeat it right after each scan (as the Radish
    "corrected" logs without odometry).
    `stamps="zero"` writes every stamp as 0. A scan every `scan_period_s`.
    """
    world = load_world("maze")
    bot = FakeBot(world, seed=5)
    follower = RouteFollower(plan_route(world, world.start, length_m=8.0, seed=5))
    rng = np.random.default_rng(5)
    lines: list[str] = []
    truth: list[Pose2D] = []
    next_odom = next_scan = 0.0
    while bot.t < duration_s:
        bot.command_velocity(*follower.command(bot.true_pose))
        bot.advance(0.02)
        t = 0.0 if stamps == "zero" else bot.t
        odom = dataclasses.replace(bot.odometry_pose, t=t)
        scan_due = bot.t >= next_scan
        if odometry == "wheels" and (bot.t >= next_odom or scan_due):
            lines.append(carmen_odom_line(odom, decimals=9))
            next_odom = bot.t + 0.1
        if scan_due:
            ranges = fan_ranges(world, bot.true_pose, beams=BEAMS, max_range_m=8.0, rng=rng)
            true = dataclasses.replace(bot.true_pose, t=t)
            lines.append(carmen_flaser_line(ranges, odom if odometry == "wheels" else true))
            if odometry == "repeat":
                lines.append(carmen_odom_line(true))
            truth.append(dataclasses.replace(bot.true_pose, t=bot.t))
            next_scan += scan_period_s
    path.write_text("\n".join(lines) + "\n")
    return truth


def test_zeroed_stamps_are_read_in_line_order(tmp_path: Path) -> None:
    write_log(tmp_path / "plain.log")
    write_log(tmp_path / "zero.log", stamps="zero")
    plain, zero = read_log(tmp_path / "plain.log"), read_log(tmp_path / "zero.log")
    assert len(plain) == len(zero) > 90
    assert plain.repairs == {}
    assert zero.repairs["unordered_scan_stamps"] == len(zero)  # a stamp of 0 orders nothing
    assert zero.repairs["scans_restamped_in_line_order"] == len(zero)
    times = [r.scan.t for r in zero.records]
    assert all(b > a for a, b in itertools.pairwise(times))
    # Odometry paired by position: the ODOM line just before each scan (written at its time).
    for a, b in zip(plain.records, zero.records, strict=True):
        assert a.odom is not None and b.odom is not None
        step = a.odom.relative_to(plain.records[0].odom)  # type: ignore[arg-type]
        same = b.odom.relative_to(zero.records[0].odom)  # type: ignore[arg-type]
        assert math.hypot(step.x - same.x, step.y - same.y) < 1e-6


@pytest.mark.slow
def test_a_log_with_zeroed_stamps_gives_the_same_map(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    write_log(tmp_path / "plain.log")
    write_log(tmp_path / "zero.log", stamps="zero")
    for name in ("plain", "zero"):
        args = ["slam", "run", str(tmp_path / f"{name}.log"), "--out", str(tmp_path / name)]
        assert main([*args, "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "zero.log: repaired:" in err and "scans read in line order" in err
    summary = json.loads((tmp_path / "zero" / "summary.json").read_text())
    assert summary["repairs"]["scans_restamped_in_line_order"] > 90
    assert summary["failed"] is None
    a, b = (read_tum(tmp_path / n / "trajectory.tum") for n in ("plain", "zero"))
    assert len(a) == len(b)
    gap = [math.hypot(p.x - q.x, p.y - q.y) for p, q in zip(a, b, strict=True)]
    assert max(gap) < 1e-6
    ga, gb = (read_map(tmp_path / n / "map.yaml") for n in ("plain", "zero"))
    assert np.array_equal(ga.cells, gb.cells)


@pytest.mark.slow
def test_a_log_without_odometry_is_mapped_by_scan_matching(tmp_path: Path) -> None:
    truth = write_log(tmp_path / "noodom.log", stamps="zero", odometry="repeat")
    log = read_log(tmp_path / "noodom.log")
    assert all(r.odom is None for r in log.records)
    assert log.repairs["scans_without_usable_odometry"] == len(log)
    assert log.repairs["odometry_lines_repeating_a_scan_pose"] == len(log)
    out = tmp_path / "out"
    args = ["slam", "run", str(tmp_path / "noodom.log"), "--out", str(out), "--no-progress"]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stats"]["motion_model"] == len(log) - 1
    trajectory = read_tum(out / "trajectory.tum")
    # Against the truth (the restamped FLASER poses), after SE(2) alignment: 0.117 m with the
    # window sized from the residuals (0.11 m with the fixed window before; 0.06 m for the
    # same drive with wheel odometry); a robot left where it started would be more than 0.5 m
    # off.
    reference = log.laser_poses
    assert len(reference) == len(truth) == len(trajectory)
    result = ate(trajectory, reference, align=True, max_gap_s=100.0)
    assert result.rmse_m < 0.15
    still = ate([dataclasses.replace(Pose2D(), t=p.t) for p in reference], reference, align=True)
    assert still.rmse_m > 0.5


@pytest.mark.slow
def test_scans_far_apart_without_odometry_are_mapped_by_scan_matching(tmp_path: Path) -> None:
    # A scan every 0.5 s: turns of up to 0.55 rad between scans, which a constant-velocity
    # guess misses by as much; the window grows from the residuals.
    write_log(
        tmp_path / "sparse.log",
        stamps="zero",
        odometry="repeat",
        duration_s=40.0,
        scan_period_s=0.5,
    )
    log = read_log(tmp_path / "sparse.log")
    assert all(r.odom is None for r in log.records) and len(log) > 75
    reference = log.laser_poses
    turns = [abs(b.relative_to(a).theta) for a, b in itertools.pairwise(reference)]
    assert max(turns) > 0.5
    run = run_log(log, log.config)
    assert run.stats.motion_model == len(log) - 1  # type: ignore[attr-defined]
    # Against the truth after SE(2) alignment: 0.149 m when written (0.30 m with the fixed
    # window 0.5 m / 0.5 rad wider than with odometry, before); left where it started: > 0.5 m.
    result = ate(run.trajectory, reference, align=True, max_gap_s=100.0)
    assert result.rmse_m < 0.2
    still = ate([dataclasses.replace(Pose2D(), t=p.t) for p in reference], reference, align=True)
    assert still.rmse_m > 0.5


def test_a_run_that_matches_nothing_fails_clearly(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lines = []
    for k in range(30):
        pose = Pose2D(0.1 * k, 0.0, 0.0, 1.0 + 0.2 * k)
        lines.append(carmen_odom_line(pose))
        # Every beam a no-return (at the sensor's maximum): nothing to match.
        lines.append(carmen_flaser_line(np.full(BEAMS, 81.9), pose))
    log = tmp_path / "blind.log"
    log.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    assert main(["slam", "run", str(log), "--out", str(out), "--no-progress"]) == 3
    err = capsys.readouterr().err
    assert "failed: scan matching placed 0% of 30 scans" in err
    assert "not a SLAM map" in err
    assert not (out / "trajectory.tum").exists() and not (out / "map.png").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failed"] and summary["matched_share"] == 0.0


def test_a_stamp_or_two_out_of_order_is_sorted_not_read_in_line_order(tmp_path: Path) -> None:
    write_log(tmp_path / "plain.log")
    lines = (tmp_path / "plain.log").read_text().splitlines()
    flaser = [k for k, line in enumerate(lines) if line.startswith("FLASER")]
    # The tenth scan stamped as the ninth (as in Intel's log: 4 such stamps of 910).
    tokens = lines[flaser[9]].split()
    tokens[-3] = tokens[-1] = lines[flaser[8]].split()[-3]
    lines[flaser[9]] = " ".join(tokens)
    (tmp_path / "one.log").write_text("\n".join(lines) + "\n")
    log = read_log(tmp_path / "one.log")
    assert log.repairs == {"scan_stamps_out_of_order_sorted": 1}
    assert log.records[1].scan.t == read_log(tmp_path / "plain.log").records[1].scan.t


def test_line_order_and_the_motion_model_are_deterministic(tmp_path: Path) -> None:
    write_log(tmp_path / "noodom.log", stamps="zero", odometry="repeat", duration_s=8.0)
    log = read_log(tmp_path / "noodom.log")
    first, again = (run_log(log, log.config) for _ in range(2))
    assert first.trajectory == again.trajectory and len(first.trajectory) > 30
    assert np.array_equal(first.grid.cells, again.grid.cells)
