"""The timeline: the recorded state at a time, for seeking backwards and forwards."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from recording_helpers import T0_US, drive_log, grid_at, scan_at

from botlab import channels as ch
from botlab.recording.timeline import Timeline


def test_state_at_is_the_latest_of_each_channel_at_or_before_t(tmp_path: Path) -> None:
    events = drive_log(tmp_path / "drive.lcm", seconds=4.0)
    with Timeline(tmp_path / "drive.lcm") as timeline:
        assert timeline.duration_s == pytest.approx((events[-1][0] - T0_US) / 1e6)
        for t_s in (3.9, 0.0, 2.51, 1.24, 0.5, 2.5):  # out of order: seeks back and forth
            state = timeline.state_at(t_s)
            stamp = T0_US + round(t_s * 1e6)
            for channel in {c for _t, c, _d in events}:
                before = [(t, d) for t, c, d in events if c == channel and t <= stamp]
                got = state.messages.get(channel)
                if not before:
                    assert got is None
                    continue
                assert got is not None and (got.timestamp_us, got.data) == before[-1]
            k = int(t_s * 8 + 1e-9)  # scans every 0.125 s
            assert state.scan is not None
            np.testing.assert_allclose(state.scan.ranges_m, scan_at(k * 0.125, k).ranges_m, 1e-6)
            if t_s < 0.5:
                assert state.grid is None
            else:
                assert state.grid is not None
                map_k = int(t_s - 0.5 + 1e-9)
                np.testing.assert_array_equal(state.grid.cells, grid_at(0, map_k).cells)
            odometry = state.trajectories[ch.MBOT_ODOMETRY]
            assert len(odometry) == int(t_s / 0.02 + 1e-9) + 1
            assert odometry[-1, 0] == pytest.approx((len(odometry) - 1) * 0.02)
            assert odometry[-1, 1] == pytest.approx(0.2 * odometry[-1, 0], abs=1e-6)
            slam = state.trajectories[ch.SLAM_POSE]  # logged 1 ms after each scan
            assert len(slam) == len([t for t, c, _d in events if c == ch.SLAM_POSE and t <= stamp])


def test_a_pose_message_that_does_not_decode_is_counted_not_shown(tmp_path: Path) -> None:
    from botlab.recording.eventlog import EventLogWriter

    events = drive_log(tmp_path / "drive.lcm", seconds=0.5)
    with (tmp_path / "drive.lcm").open("ab") as file:
        writer = EventLogWriter(file)
        writer.write(events[-1][0] + 1, ch.TRUE_POSE, b"\x00" * 28)
        writer.write(events[-1][0] + 2, ch.TRUE_POSE, b"short")
        writer.write(events[-1][0] + 3, ch.LIDAR, b"not a scan")
        writer.close()
    with Timeline(tmp_path / "drive.lcm") as timeline:
        state = timeline.state_at(timeline.duration_s)
        truths = [e for e in events if e[1] == ch.TRUE_POSE]
        assert len(state.trajectories[ch.TRUE_POSE]) == len(truths)
        assert state.scan is None and state.messages[ch.LIDAR].data == b"not a scan"
        assert timeline.undecodable == {ch.TRUE_POSE: 2, ch.LIDAR: 1}
