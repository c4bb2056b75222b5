"""Log readers on small logs written here: BreezySLAM .dat, CARMEN, LCM (lcm.EventLog)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from botlab.codec import pose_to_lcm, scan_to_lcm
from botlab.types import LidarScan, Pose2D
from server.slam.logs import (
    DAT_BEAMS,
    DAT_MARGIN_BEAMS,
    LogFormatError,
    carmen_fan,
    carmen_flaser_line,
    carmen_odom_line,
    read_log,
    without_odometry,
)

M_PER_TICK = 2 * math.pi * 0.077 / 2000


def dat_line(t_us: int, left: int, right: int, range_mm: int) -> str:
    aux = ["0"] * 20
    ranges = [str(range_mm)] * DAT_BEAMS
    return " ".join([str(t_us), "14000", str(left), str(right), *aux, *ranges, "0"])


def test_dat_reader_turns_ticks_into_odometry_and_drops_the_margins(tmp_path: Path) -> None:
    path = tmp_path / "tiny.dat"
    lines = [
        dat_line(1_000_000, 1000, 1000, 1500),
        dat_line(1_100_000, 1100, 1100, 1400),  # both wheels +100 ticks: straight
        dat_line(1_200_000, 1100, 1200, 0),  # right +100: turn left on the spot-ish
    ]
    path.write_text("\n".join(lines) + "\n")
    log = read_log(path)
    assert log.kind == "dat" and len(log) == 3
    first, second, third = (r.scan for r in log)
    assert len(first) == DAT_BEAMS - 2 * DAT_MARGIN_BEAMS
    assert first.ranges_m[0] == pytest.approx(1.5) and third.ranges_m.max() == 0.0
    assert second.t == pytest.approx(1.1)
    assert np.all(np.diff(first.thetas_rad) > 0) and abs(first.thetas_rad.mean()) < 1e-9
    assert np.all(np.diff(first.times_s) > 0) and first.t - 0.1 < first.times_s[0]
    assert first.times_s[-1] < first.t
    odom2, odom3 = log.records[1].odom, log.records[2].odom
    assert odom2 is not None and odom3 is not None
    assert odom2.x == pytest.approx(100 * M_PER_TICK) and odom2.theta == pytest.approx(0.0)
    assert odom3.theta == pytest.approx(100 * M_PER_TICK / 0.330)
    assert log.config.laser_offset_x_m == pytest.approx(0.145)


def test_dat_ranges_in_fractional_mm_are_read_and_words_refused(tmp_path: Path) -> None:
    path = tmp_path / "fractional.dat"
    tokens = dat_line(1, 0, 0, 100).split()
    kept_beam = 4 + 20 + DAT_MARGIN_BEAMS  # time, 14000, two wheel ticks, 20 aux, the margin
    tokens[kept_beam] = "1500.5"
    path.write_text(" ".join(tokens) + "\n")
    first = read_log(path).records[0].scan
    assert first.ranges_m[0] == pytest.approx(1.5005) and first.ranges_m[1] == 0.1
    tokens[kept_beam] = "12abc"
    path.write_text(" ".join(tokens) + "\n")
    with pytest.raises(LogFormatError, match=":1:"):
        read_log(path)


def test_dat_reader_reports_the_bad_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.dat"
    path.write_text(dat_line(1, 0, 0, 100) + "\n1 2 3\n")
    with pytest.raises(LogFormatError, match=":2:"):
        read_log(path)


def test_carmen_reader_reads_flaser_robotlaser_and_odom(tmp_path: Path) -> None:
    n = 181
    ranges = " ".join(["2.0"] * n)
    flaser = f"FLASER {n} {ranges} 1.1 0.0 0.0 1.0 0.0 0.0 10.0 host 10.0"
    robot = (
        "ROBOTLASER1 0 -1.5708 3.1416 0.0174533 8.0 0.1 0 3 1.0 9.0 2.0 0 "
        "0.087758 0.047943 0.5 0.0 0.0 0.5 0 0 0 0 0 11.0 host 11.0"
    )
    odom = [
        f"ODOM {x:.1f} 0.0 0.0 0 0 0 {t:.1f} host {t:.1f}" for x, t in ((0.9, 9.5), (1.1, 10.5))
    ]
    path = tmp_path / "run.log"
    path.write_text("\n".join(["# comment", "PARAM x y", odom[0], flaser, odom[1], robot]) + "\n")
    log = read_log(path)
    assert log.kind == "carmen" and len(log) == 2
    f, r = log.records
    assert len(f.scan) == n and f.scan.thetas_rad[0] == pytest.approx(-math.pi / 2)
    assert f.scan.thetas_rad[-1] == pytest.approx(math.pi / 2)
    assert f.odom is not None and f.odom.x == pytest.approx(1.0)  # interpolated from ODOM
    assert r.scan.ranges_m.tolist() == [1.0, 0.0, 2.0]  # 9.0 ≥ max range 8.0: no return
    assert r.scan.thetas_rad[1] == pytest.approx(-1.5708 + 0.0174533)
    assert log.config.laser_offset_x_m == pytest.approx(0.1, abs=1e-5)


def test_carmen_fan_steps() -> None:
    assert np.diff(carmen_fan(181))[0] == pytest.approx(math.radians(1.0))
    assert np.diff(carmen_fan(180))[0] == pytest.approx(math.radians(1.0))
    assert np.diff(carmen_fan(361))[0] == pytest.approx(math.radians(0.5))


def test_carmen_reader_reports_a_truncated_message(tmp_path: Path) -> None:
    path = tmp_path / "bad.log"
    path.write_text("FLASER 5 1.0 2.0\n")
    with pytest.raises(LogFormatError, match="FLASER"):
        read_log(path)


def test_lcm_reader_interpolates_odometry_and_truth_and_skips_garbage(tmp_path: Path) -> None:
    import lcm

    path = tmp_path / "run.lcm"
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for k in range(11):  # odometry and truth at 10 Hz from t = 1.0 s, moving 1 m/s along x
        t = 1.0 + 0.1 * k
        log.write_event(
            int(t * 1e6), "MBOT_ODOMETRY", pose_to_lcm(Pose2D(t - 1.0, 0, 0, t)).encode()
        )
        truth = Pose2D(t - 1.0 + 0.2, 0.1, 0.0, t)
        log.write_event(int(t * 1e6), "TRUE_POSE", pose_to_lcm(truth).encode())
    thetas = np.linspace(0.1, 2 * math.pi, 4)
    for t in (1.25, 1.55):
        scan = LidarScan(t, np.array([1.0, 2.0, 0.0, 3.0]), thetas, np.full(4, t))
        log.write_event(int(t * 1e6), "LIDAR", scan_to_lcm(scan).encode())
    log.write_event(2_000_000, "LIDAR", b"\x00garbage")
    log.write_event(2_000_000, "OTHER", b"ignored")
    log.close()
    read = read_log(path)
    assert read.kind == "lcm" and len(read) == 2
    first = read.records[0]
    assert first.odom is not None and first.odom.x == pytest.approx(0.25, abs=1e-6)
    assert first.truth is not None and first.truth.x == pytest.approx(0.45, abs=1e-6)
    assert first.scan.ranges_m[1] == pytest.approx(2.0)
    assert len(read.truth) == 11 and read.dropped == 1


def test_without_odometry_keeps_scans_and_reference(tmp_path: Path) -> None:
    lines = []
    for k in range(5):
        odom = Pose2D(0.1 * k, 0.0, 0.0, 1.0 + k)
        corrected = Pose2D(0.1 * k, 0.01 * k, 0.02 * k, 1.0 + k)
        lines.append(carmen_odom_line(odom))
        lines.append(carmen_flaser_line(np.full(181, 2.0), corrected))
    (tmp_path / "a.log").write_text("\n".join(lines) + "\n")
    log = read_log(tmp_path / "a.log")
    assert all(r.odom is not None for r in log.records)
    bare = without_odometry(log)
    assert len(bare) == len(log) == 5
    assert all(r.odom is None for r in bare.records)
    assert all(a.scan is b.scan for a, b in zip(bare.records, log.records, strict=True))
    assert bare.laser_poses == log.laser_poses and len(bare.laser_poses) == 5
    assert all(r.odom is not None for r in log.records)  # the log given is left as it was
