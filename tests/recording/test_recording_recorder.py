"""The recorder: every channel into a log that LCM's tools read, crash-safe, capped."""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import lcm
import pytest

from botlab.bus import Bus
from botlab.cli import command
from botlab.codec import pose_to_lcm
from botlab.recording.catalog import list_recordings, recording_info, sidecar_path
from botlab.recording.eventlog import EventLogReader
from botlab.recording.recorder import SIZE_CAP, Recorder, RecorderConfig
from botlab.types import Pose2D


def publish_poses(bus: Bus, channel: str, count: int, period_s: float = 0.002) -> None:
    for k in range(count):
        bus.publish(channel, pose_to_lcm(Pose2D(k * 0.01, 0.0, 0.0, k * 0.02)))
        time.sleep(period_s)


def wait_for(predicate: object, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():  # type: ignore[operator]
        if time.monotonic() > deadline:
            raise AssertionError("timed out")
        time.sleep(0.02)


def test_records_every_channel_with_counts_index_and_listing(tmp_path: Path, lcm_url: str) -> None:
    bus = Bus(lcm_url)
    recorder = Recorder(tmp_path / "run.lcm", lcm_url=lcm_url)
    recorder.start()
    publish_poses(bus, "MBOT_ODOMETRY", 40)
    publish_poses(bus, "SOMETHING_ELSE", 7)
    bus.publish_bytes("NOT_LCM_TYPED", b"\x00\x01garbage")
    wait_for(lambda: sum(recorder.status().messages.values()) == 48)
    status = recorder.status()
    assert status.recording and status.stop_reason is None
    assert status.messages == {"MBOT_ODOMETRY": 40, "NOT_LCM_TYPED": 1, "SOMETHING_ELSE": 7}
    assert status.disk_total_bytes >= status.disk_free_bytes > 0
    info = recorder.stop()
    assert not recorder.recording and recorder.status().stop_reason == "stopped"
    assert info.complete and info.messages_per_channel() == status.messages
    assert info.size_bytes == (tmp_path / "run.lcm").stat().st_size
    events = list(lcm.EventLog(str(tmp_path / "run.lcm"), "r"))
    assert len(events) == 48
    assert all(a.timestamp <= b.timestamp for a, b in itertools.pairwise(events))
    assert info.start_us == events[0].timestamp and info.end_us == events[-1].timestamp
    (listed,) = list_recordings(tmp_path)
    assert listed == info


def test_a_log_without_index_is_scanned_and_the_index_saved(tmp_path: Path) -> None:
    path = tmp_path / "lcmlog-2024-05-01.00"
    log = lcm.EventLog(str(path), "w")
    for k in range(5):
        log.write_event(1_000_000 + k * 250_000, "LIDAR" if k % 2 else "MBOT_IMU", b"x" * k)
    log.close()
    (info,) = list_recordings(tmp_path)
    assert not info.complete and info.duration_s == pytest.approx(1.0)
    assert info.messages_per_channel() == {"LIDAR": 2, "MBOT_IMU": 3}
    assert json.loads(sidecar_path(path).read_text())["channels"]["LIDAR"]["bytes"] == 4
    tail = b"\xed\xa1\xda\x01 half an event"
    with path.open("ab") as handle:  # the log grew: the old index no longer matches
        handle.write(tail)
    grown = recording_info(path)
    assert grown.messages == 5 and grown.truncated_bytes == len(tail)


def test_the_size_cap_stops_recording_cleanly(tmp_path: Path, lcm_url: str) -> None:
    bus = Bus(lcm_url)
    cap = 2000
    recorder = Recorder(
        tmp_path / "capped.lcm", lcm_url=lcm_url, config=RecorderConfig(max_bytes=cap)
    )
    recorder.start()
    publish_poses(bus, "MBOT_ODOMETRY", 100)
    assert recorder.wait(10.0)
    info = recorder.stop()
    size = (tmp_path / "capped.lcm").stat().st_size
    event_bytes = 28 + len("MBOT_ODOMETRY") + 8 + 20  # header, channel, fingerprint, fields
    assert info.stop_reason == SIZE_CAP and info.complete
    assert cap - event_bytes < size <= cap and info.size_bytes == size
    assert info.messages == size // event_bytes
    assert len(list(lcm.EventLog(str(tmp_path / "capped.lcm"), "r"))) == info.messages


def test_refuses_to_overwrite_a_log(tmp_path: Path, lcm_url: str) -> None:
    (tmp_path / "x.lcm").write_bytes(b"precious")
    with pytest.raises(FileExistsError):
        Recorder(tmp_path / "x.lcm", lcm_url=lcm_url).start()
    assert (tmp_path / "x.lcm").read_bytes() == b"precious"


def test_kill_9_loses_at_most_the_last_second(tmp_path: Path, lcm_url: str) -> None:
    """`botlab record` killed with SIGKILL: every message sent over 1 s before is in the log."""
    out = tmp_path / "killed.lcm"
    recorder = subprocess.Popen(
        command("record", str(out), "--lcm-url", lcm_url),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    bus = Bus(lcm_url)
    sent: list[tuple[int, float]] = []
    try:
        wait_for(out.exists)

        def recording() -> bool:  # subscribed and writing: a probe reached the file
            bus.publish_bytes("PROBE", b"?")
            return out.stat().st_size > 0

        wait_for(recording)
        stop = threading.Event()

        def send() -> None:
            k = 0
            while not stop.is_set():
                bus.publish("MBOT_ODOMETRY", pose_to_lcm(Pose2D(float(k), 0.0, 0.0, k)))
                sent.append((k, time.monotonic()))
                k += 1
                time.sleep(0.01)

        sender = threading.Thread(target=send)
        sender.start()
        time.sleep(2.5)
        killed_at = time.monotonic()
        os.kill(recorder.pid, signal.SIGKILL)
        recorder.wait()
        stop.set()
        sender.join()
    finally:
        if recorder.poll() is None:
            recorder.kill()
    with EventLogReader(out) as reader:
        recorded = {  # the recorder's own DIAGNOSTICS (disk) are in the log too
            round(pose_from_bytes(e.data)) for e in reader.events() if e.channel == "MBOT_ODOMETRY"
        }
    must_have = {k for k, at in sent if at < killed_at - 1.0}
    assert len(must_have) > 50
    assert must_have <= recorded


def pose_from_bytes(data: bytes) -> float:
    from lcmtypes import pose2D_t

    return float(pose2D_t.decode(data).x)
