"""`botlab record OUT.lcm`: every channel of the bus into a standard LCM event log."""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

from botlab import codec
from botlab.bus import Bus
from botlab.channels import DEFAULT_LCM_URL, DIAGNOSTICS
from botlab.codes import DiagnosticLevel
from botlab.nodes import stop_on_signals
from botlab.recording.health import disk_diagnostic
from botlab.recording.recorder import Recorder, RecorderConfig

log = logging.getLogger(__name__)

STATUS_PERIOD_S = 10.0
DISK_CHECK_PERIOD_S = 1.0
WARN_FREE_FACTOR = 4
"""A disk with less than this many times the recorder's stop margin free raises a warning."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", type=Path, help="the log to write (lcm-logger format)")
    parser.add_argument("--lcm-url", default=DEFAULT_LCM_URL, help="LCM URL of the bus")
    parser.add_argument(
        "--channels", default=".*", metavar="REGEX", help="channels to record (default all)"
    )
    parser.add_argument(
        "--max-bytes", type=int, default=None, help="stop cleanly before the log passes N bytes"
    )
    parser.add_argument(
        "--duration", type=float, default=0.0, help="stop after this many seconds (0: never)"
    )
    parser.add_argument("--force", action="store_true", help="overwrite OUT if it exists")


class DiskReporter:
    """Reports the recorder's disk on DIAGNOSTICS: on a change, every second while not OK."""

    def __init__(self, lcm_url: str, config: RecorderConfig) -> None:
        self.config = config
        self.last: DiagnosticLevel | None = None
        self.next_s = 0.0
        try:
            self.bus: Bus | None = Bus(lcm_url)
        except RuntimeError as exc:
            log.warning("disk reports not published: %s", exc)
            self.bus = None

    def check(self, recorder: Recorder, now_s: float) -> None:
        if self.bus is None or (now_s < self.next_s and self.last is not None):
            return
        self.next_s = now_s + DISK_CHECK_PERIOD_S
        s = recorder.status()
        report = disk_diagnostic(
            path=s.path,
            recording=s.recording,
            stop_reason=s.stop_reason,
            size_bytes=s.size_bytes,
            disk_free_bytes=s.disk_free_bytes,
            min_free_bytes=self.config.min_free_bytes,
            warn_free_bytes=WARN_FREE_FACTOR * self.config.min_free_bytes,
            t=time.time(),
        )
        if report.level != DiagnosticLevel.OK or report.level != self.last:
            self.bus.send(DIAGNOSTICS, codec.DIAGNOSTIC, report)
        self.last = report.level

    def close(self) -> None:
        if self.bus is not None:
            self.bus.stop()


def run(args: argparse.Namespace) -> int:
    out: Path = args.out
    if out.exists():
        if not args.force:
            sys.stderr.write(f"botlab record: {out} exists (--force overwrites it)\n")
            return 2
        out.unlink()
    try:
        config = RecorderConfig(channels_regex=args.channels, max_bytes=args.max_bytes)
        recorder = Recorder(out, lcm_url=args.lcm_url, config=config)
        recorder.start()
    except (ValueError, OSError, RuntimeError) as exc:
        sys.stderr.write(f"botlab record: {exc}\n")
        return 2
    disk = DiskReporter(args.lcm_url, config)
    started = time.monotonic()
    next_status = started + STATUS_PERIOD_S
    with stop_on_signals() as stop:
        while not stop.is_set() and not recorder.wait(0.2):
            now = time.monotonic()
            if args.duration and now - started >= args.duration:
                break
            disk.check(recorder, now)
            if now >= next_status:
                status = recorder.status()
                log.info("%d bytes, %s", status.size_bytes, status.messages)
                next_status = now + STATUS_PERIOD_S
    info = recorder.stop()
    disk.check(recorder, float("inf"))
    disk.close()
    sys.stdout.write(
        f"{out}: {info.messages} messages on {len(info.channels)} channels, "
        f"{info.size_bytes} bytes, {info.duration_s:.1f} s ({info.stop_reason}"
        f"{f', {info.dropped} dropped' if info.dropped else ''})\n"
    )
    return 0
