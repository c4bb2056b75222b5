"""The recorder's disk as a DIAGNOSTICS report: space running out, recording stopped.

Pure: a `RecorderStatus` in, a `botlab.messages.Diagnostic` out (`botlab record` publishes it
on the bus it records, so the ground station shows it as an alert).
"""

from __future__ import annotations

from pathlib import Path

from botlab.codes import DiagnosticLevel
from botlab.messages import Diagnostic

SOURCE = "recorder"
NAME = "disk"
MB = 1_000_000


def disk_diagnostic(
    *,
    path: str,
    recording: bool,
    stop_reason: str | None,
    size_bytes: int,
    disk_free_bytes: int,
    min_free_bytes: int,
    warn_free_bytes: int,
    t: float = 0.0,
) -> Diagnostic:
    """How the recording of `path` stands with its disk.

    Args:
        path: The log.
        recording: Still recording.
        stop_reason: Why it stopped ("disk full", "write error", "size cap", "stopped"), or None.
        size_bytes: Written so far, bytes.
        disk_free_bytes: Free space on its file system, bytes.
        min_free_bytes: The recorder stops below this, bytes.
        warn_free_bytes: Below this a warning is raised, bytes.
        t: Time stamp, s.
    """
    name = Path(path).name
    figures = {"disk_free_bytes": float(disk_free_bytes), "size_bytes": float(size_bytes)}
    written = f"{size_bytes / MB:.1f} MB written"
    if stop_reason in ("disk full", "write error"):
        why = "the disk is full" if stop_reason == "disk full" else "writing failed"
        level = DiagnosticLevel.ERROR
        message = f"recording {name} stopped: {why} ({disk_free_bytes / MB:.0f} MB free, {written})"
    elif recording and disk_free_bytes < warn_free_bytes:
        level = DiagnosticLevel.WARN
        message = (
            f"disk almost full while recording {name}: {disk_free_bytes / MB:.0f} MB free; "
            f"recording stops below {min_free_bytes / MB:.0f} MB ({written})"
        )
    else:
        level = DiagnosticLevel.OK
        message = f"recording {name}: {disk_free_bytes / MB:.0f} MB free ({written})"
    occurrences = 0 if level == DiagnosticLevel.OK else 1
    return Diagnostic(
        SOURCE, NAME, level, message, occurrences, tuple(figures), tuple(figures.values()), t
    )
