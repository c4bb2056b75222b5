"""`botlab slam run` on a small log, and the map / trajectory files it writes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from slam_dat import write_room_dat

from botlab.cli import main
from botlab.types import OccupancyGrid, Pose2D
from server.slam.logs import dat_beam_angles
from server.slam.mapio import read_map, read_tum, write_map, write_tum


def test_slam_run_writes_map_and_trajectories(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = write_room_dat(tmp_path / "room.dat", scans=12)
    out = tmp_path / "out"
    assert main(["slam", "run", str(log), "--out", str(out), "--param", "max_search_iter=200"]) == 0
    assert "12 scans" in capsys.readouterr().out
    meta = yaml.safe_load((out / "map.yaml").read_text())
    assert meta["image"] == "map.pgm" and meta["resolution"] == pytest.approx(0.04)
    grid = read_map(out / "map.yaml")
    # The map grows to the room seen (6 m x 4 m), not a fixed square.
    assert grid.width * 0.04 >= 6.0 and grid.height * 0.04 >= 4.0 and grid.width < 400
    assert (grid.cells > 50).any() and (grid.cells < -50).any()
    frame = yaml.safe_load((out / "frame.yaml").read_text())
    assert frame["map_frame_in_log_frame"] == [0.0, 0.0, 0.0]  # the .dat odometry starts at 0
    assert (out / "map.png").stat().st_size > 0
    trajectory = read_tum(out / "trajectory.tum")
    assert len(trajectory) == 12 and trajectory[0].x == pytest.approx(0.0)
    csv_lines = (out / "trajectory.csv").read_text().splitlines()
    assert csv_lines[0] == "t_s,x_m,y_m,theta_rad" and len(csv_lines) == 13


def test_rmhc_method_keeps_the_seeds_fixed_map(tmp_path: Path) -> None:
    log = write_room_dat(tmp_path / "room.dat", scans=6)
    out = tmp_path / "out"
    assert main(["slam", "run", str(log), "--out", str(out), "--method", "rmhc"]) == 0
    assert read_map(out / "map.yaml").width == 800  # BreezySLAM's 800 px over 32 m


def test_slam_run_rejects_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.dat"
    bad.write_text("1 2 3\n")
    assert main(["slam", "run", str(bad), "--out", str(tmp_path / "o")]) == 2
    log = write_room_dat(tmp_path / "room.dat", scans=2)
    assert main(["slam", "run", str(log), "--out", str(tmp_path / "o"), "--param", "nope=1"]) == 2
    assert "unknown SLAM parameter" in capsys.readouterr().err


def test_map_files_round_trip(tmp_path: Path) -> None:
    cells = np.zeros((30, 40), np.int8)
    cells[5, :] = 127
    cells[10:20, 10:20] = -127
    grid = OccupancyGrid(cells, -1.0, 2.0, 0.05)
    write_map(grid, tmp_path / "m")
    back = read_map(tmp_path / "m.yaml")
    assert (back.origin_x_m, back.origin_y_m, back.cell_size_m) == (-1.0, 2.0, 0.05)
    assert np.abs(back.cells.astype(int) - cells).max() <= 1  # row 0 stays the lowest y


def test_tum_round_trip(tmp_path: Path) -> None:
    poses = [Pose2D(1.0, -2.0, 3.0, 0.5), Pose2D(0.0, 0.0, -math.pi / 2, 1.0)]
    write_tum(poses, tmp_path / "t.tum")
    back = read_tum(tmp_path / "t.tum")
    for a, b in zip(poses, back, strict=True):
        assert (b.t, b.x, b.y) == pytest.approx((a.t, a.x, a.y))
        assert b.theta == pytest.approx(a.theta, abs=1e-6)


def test_dat_angles_span_240_degrees() -> None:
    angles = dat_beam_angles()
    assert angles.size == 682
    assert math.degrees(angles[-1] - angles[0]) == pytest.approx(240.0)
