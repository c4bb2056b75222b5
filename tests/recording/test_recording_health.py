"""The recorder's disk as a DIAGNOSTICS report, pure and through `botlab record`'s reporter."""

from __future__ import annotations

import shutil
import threading
import time
from pathlib import Path

from botlab import codec
from botlab.bus import Bus
from botlab.channels import DIAGNOSTICS
from botlab.codes import DiagnosticLevel
from botlab.messages import Diagnostic
from botlab.recording.cli_record import DiskReporter
from botlab.recording.health import disk_diagnostic
from botlab.recording.recorder import Recorder, RecorderConfig

MB = 1_000_000


def report(**changes: object) -> Diagnostic:
    base: dict[str, object] = {
        "path": "/logs/run.lcm",
        "recording": True,
        "stop_reason": None,
        "size_bytes": 3 * MB,
        "disk_free_bytes": 900 * MB,
        "min_free_bytes": 64 * MB,
        "warn_free_bytes": 256 * MB,
    }
    return disk_diagnostic(**{**base, **changes})  # type: ignore[arg-type]


def test_plenty_of_room_low_room_and_a_full_disk() -> None:
    ok = report()
    assert (ok.source, ok.name, ok.level) == ("recorder", "disk", DiagnosticLevel.OK)
    low = report(disk_free_bytes=200 * MB)
    assert low.level == DiagnosticLevel.WARN and "200 MB free" in low.message
    assert "run.lcm" in low.message and low.figures()["disk_free_bytes"] == 200 * MB
    full = report(recording=False, stop_reason="disk full", disk_free_bytes=50 * MB)
    assert full.level == DiagnosticLevel.ERROR and "stopped: the disk is full" in full.message
    failed = report(recording=False, stop_reason="write error")
    assert failed.level == DiagnosticLevel.ERROR and "writing failed" in failed.message
    capped = report(recording=False, stop_reason="size cap", disk_free_bytes=10 * MB)
    assert capped.level == DiagnosticLevel.OK  # a size cap is what was asked for


def test_a_recorder_that_stops_for_a_full_disk_reports_it_on_the_bus(
    tmp_path: Path, lcm_url: str
) -> None:
    seen: list[Diagnostic] = []
    got = threading.Event()
    listener = Bus(lcm_url)

    def on_report(d: Diagnostic) -> None:
        seen.append(d)
        if d.level == DiagnosticLevel.ERROR:
            got.set()

    listener.subscribe(DIAGNOSTICS, codec.DIAGNOSTIC, on_report)
    listener.start()
    # a stop margin larger than the free space: the recorder stops at its first disk check
    free = shutil.disk_usage(tmp_path).free
    config = RecorderConfig(min_free_bytes=free + 10**12, flush_period_s=0.05)
    recorder = Recorder(tmp_path / "run.lcm", lcm_url=lcm_url, config=config)
    reporter = DiskReporter(lcm_url, config)
    try:
        recorder.start()
        assert recorder.wait(5.0)
        recorder.stop()
        reporter.check(recorder, time.monotonic())
        assert got.wait(5.0), seen
    finally:
        reporter.close()
        listener.stop()
    error = next(d for d in seen if d.level == DiagnosticLevel.ERROR)
    assert "the disk is full" in error.message and error.occurrences == 1
