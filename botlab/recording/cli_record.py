"""`botlab record OUT.lcm`: every channel of the bus into a standard LCM event log."""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

from botlab.channels import DEFAULT_LCM_URL
from botlab.nodes import stop_on_signals
from botlab.recording.recorder import Recorder, RecorderConfig

log = logging.getLogger(__name__)

STATUS_PERIOD_S = 10.0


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
    started = time.monotonic()
    next_status = started + STATUS_PERIOD_S
    with stop_on_signals() as stop:
        while not stop.is_set() and not recorder.wait(0.2):
            now = time.monotonic()
            if args.duration and now - started >= args.duration:
                break
            if now >= next_status:
                status = recorder.status()
                log.info("%d bytes, %s", status.size_bytes, status.messages)
                next_status = now + STATUS_PERIOD_S
    info = recorder.stop()
    sys.stdout.write(
        f"{out}: {info.messages} messages on {len(info.channels)} channels, "
        f"{info.size_bytes} bytes, {info.duration_s:.1f} s ({info.stop_reason}"
        f"{f', {info.dropped} dropped' if info.dropped else ''})\n"
    )
    return 0
