"""Other logs into LCM logs: .dat and CARMEN through the SLAM log readers, MCAP both ways."""

from __future__ import annotations

import gzip
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from recording_helpers import drive_log, write_box_dat

from botlab import channels as ch
from botlab.cli import command
from botlab.recording.eventlog import EventLogReader
from botlab.recording.mcap_export import export_mcap
from lcmtypes import lidar_t, occupancy_grid_t, pose2D_t
from server.recording.convert import convert
from server.slam.config import BREEZYSLAM_DAT
from server.slam.logs import read_log
from server.slam.slam import CoreSlam


def events_of(path: Path) -> list[tuple[int, str, bytes]]:
    with EventLogReader(path) as reader:
        return [(e.timestamp_us, e.channel, e.data) for e in reader.events()]


def test_dat_converts_to_an_lcm_log_that_gives_the_same_slam(tmp_path: Path) -> None:
    dat = write_box_dat(tmp_path / "box.dat", scans=25)
    result = convert(dat, tmp_path / "box.lcm")
    assert result.messages == {ch.LIDAR: 25, ch.MBOT_ODOMETRY: 25}
    assert "laser_offset_x_m=0.145" in result.slam_params
    direct, converted = read_log(dat), read_log(tmp_path / "box.lcm")
    assert len(converted) == len(direct) == 25
    for a, b in zip(direct, converted, strict=True):
        assert b.scan.t == pytest.approx(a.scan.t, abs=1e-6)
        np.testing.assert_allclose(b.scan.ranges_m, a.scan.ranges_m, rtol=1e-6)  # float32
        np.testing.assert_allclose(b.scan.thetas_rad, a.scan.thetas_rad, atol=1e-6)
        assert a.odom is not None and b.odom is not None
        assert (b.odom.x, b.odom.y) == pytest.approx((a.odom.x, a.odom.y), abs=1e-6)
    slam_direct, slam_converted = CoreSlam(BREEZYSLAM_DAT), CoreSlam(BREEZYSLAM_DAT)
    for a, b in zip(direct, converted, strict=True):
        pa, pb = slam_direct.update(a.scan, a.odom), slam_converted.update(b.scan, b.odom)
        assert math.hypot(pa.x - pb.x, pa.y - pb.y) < 0.01
    assert slam_direct.pose.x == pytest.approx(0.3 * 2.4, abs=0.05)  # map frame = odometry's


def carmen_text(scans: int = 6) -> str:
    lines = []
    n = 181
    angles = -math.pi / 2 + np.arange(n) * math.pi / (n - 1)
    for k in range(scans):
        t, x = 100.0 + 0.2 * k, -1.0 + 0.05 * k
        lines.append(f"ODOM {x - 0.01:.3f} 0.0 0.0 0 0 0 {t - 0.1:.3f} host {t - 0.1:.3f}")
        ranges = " ".join(f"{r:.3f}" for r in box_ranges_for(x + 0.1, angles))
        lines.append(
            f"FLASER {n} {ranges} {x + 0.1:.3f} 0.0 0.0 {x:.3f} 0.0 0.0 {t:.3f} host {t:.3f}"
        )
    return "\n".join(lines) + "\n"


def box_ranges_for(x_m: float, angles: np.ndarray) -> np.ndarray:
    from recording_helpers import box_ranges

    return box_ranges(x_m, 0.0, 0.0, angles)


@pytest.mark.parametrize("packed", [False, True])
def test_carmen_converts_with_odometry_at_each_scan(tmp_path: Path, packed: bool) -> None:
    source = tmp_path / ("run.log.gz" if packed else "run.log")
    if packed:
        source.write_bytes(gzip.compress(carmen_text().encode()))
    else:
        source.write_text(carmen_text())
    out = subprocess.run(
        command("convert", str(source), str(tmp_path / "run.lcm")),
        capture_output=True,
        text=True,
        check=True,
    )
    assert "LIDAR 6" in out.stdout and "laser_offset_x_m=0.1" in out.stdout
    events = events_of(tmp_path / "run.lcm")
    assert [c for _t, c, _d in events] == [ch.MBOT_ODOMETRY, ch.LIDAR] * 6
    scan = lidar_t.decode(events[-1][2])
    assert scan.num_ranges == 181 and scan.utime == events[-1][0] == 101_000_000
    odom = pose2D_t.decode(events[4][2])  # scan 2 at 100.4 s: ODOM lines at 100.3 and 100.5 s
    assert odom.x == pytest.approx((-0.91 - 0.86) / 2, abs=1e-4)


def test_mcap_with_raw_channels_converts_back_byte_for_byte(tmp_path: Path) -> None:
    events = drive_log(tmp_path / "drive.lcm", seconds=2.0)
    export_mcap(tmp_path / "drive.lcm", tmp_path / "drive.mcap")
    result = convert(tmp_path / "drive.mcap", tmp_path / "back.lcm")
    assert result.skipped == {"/tf": 148}  # transforms come from the poses
    back = events_of(tmp_path / "back.lcm")
    assert sorted(back) == sorted(events)


def test_mcap_in_foxglove_schemas_only_converts_to_mbot_types(tmp_path: Path) -> None:
    events = drive_log(tmp_path / "drive.lcm", seconds=2.0)
    export_mcap(tmp_path / "drive.lcm", tmp_path / "drive.mcap", include_raw=False)
    result = convert(tmp_path / "drive.mcap", tmp_path / "back.lcm")
    assert set(result.skipped) == {"/tf"}
    back = events_of(tmp_path / "back.lcm")
    original = {c: [(t, d) for t, cc, d in events if cc == c] for _t, c, _d in events}
    converted = {c: [(t, d) for t, cc, d in back if cc == c] for _t, c, _d in back}
    assert set(converted) == set(original)
    for channel in (ch.SLAM_STATUS, ch.MBOT_VEL_CMD, ch.MOTION_CMD):  # JSON → the same bytes
        assert converted[channel] == original[channel]
    for (t0, d0), (t1, d1) in zip(original[ch.LIDAR], converted[ch.LIDAR], strict=True):
        a, b = lidar_t.decode(d0), lidar_t.decode(d1)
        assert t0 == t1 and b.num_ranges == a.num_ranges
        np.testing.assert_allclose(b.ranges, a.ranges, rtol=1e-6)
        np.testing.assert_allclose(b.thetas, a.thetas, atol=1e-5)  # evenly spread, as sent
    for (_t0, d0), (_t1, d1) in zip(original[ch.SLAM_MAP], converted[ch.SLAM_MAP], strict=True):
        a, b = occupancy_grid_t.decode(d0), occupancy_grid_t.decode(d1)
        assert (b.width, b.height, b.cells) == (a.width, a.height, a.cells)
        assert (b.origin_x, b.origin_y) == pytest.approx((a.origin_x, a.origin_y))
    for channel in (ch.SLAM_POSE, ch.MBOT_ODOMETRY, ch.TRUE_POSE):
        for (_t0, d0), (_t1, d1) in zip(original[channel], converted[channel], strict=True):
            a, b = pose2D_t.decode(d0), pose2D_t.decode(d1)
            assert (b.x, b.y, b.theta) == pytest.approx((a.x, a.y, a.theta), abs=1e-6)
