"""A folder of recordings: each `NAME.lcm` with its index sidecar `NAME.lcm.json`.

The recorder writes the sidecar when it closes a log. A log without one (a crash, a log made
by `lcm-logger`), or whose size no longer matches its sidecar (still growing, or appended to),
is indexed by scanning its event headers, which skips the message bytes, and the sidecar is
written again (marked incomplete).
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

from botlab.recording.eventlog import EventLogReader
from botlab.recording.index import IndexBuilder, RecordingInfo, info_from_json, info_to_json

log = logging.getLogger(__name__)

LOG_SUFFIXES = (".lcm", ".lcmlog")
SIDECAR_SUFFIX = ".json"


def is_log_name(name: str) -> bool:
    """`*.lcm`, `*.lcmlog`, or lcm-logger's default `lcmlog-YYYY-MM-DD.NN`."""
    return name.endswith(LOG_SUFFIXES) or (
        name.startswith("lcmlog") and "." in name and not name.endswith(SIDECAR_SUFFIX)
    )


def sidecar_path(log_path: Path) -> Path:
    return log_path.with_name(log_path.name + SIDECAR_SUFFIX)


def scan_log(log_path: Path) -> RecordingInfo:
    """Index a log by reading its event headers."""
    with EventLogReader(log_path) as reader:
        builder = IndexBuilder().add_headers(reader.headers())
        return builder.build(
            log_path.name,
            reader.size(),
            complete=False,
            skipped_bytes=reader.skipped_bytes,
            truncated_bytes=reader.truncated_bytes,
        )


def write_sidecar(log_path: Path, info: RecordingInfo) -> None:
    """Write the sidecar atomically (a reader never sees half of it)."""
    target = sidecar_path(log_path)
    temporary = target.with_name(f".{target.name}.tmp")
    temporary.write_text(json.dumps(info_to_json(info), indent=1) + "\n")
    os.replace(temporary, target)


def read_sidecar(log_path: Path) -> RecordingInfo | None:
    """The sidecar's index if it exists, parses and matches the log's size; else None."""
    try:
        info = info_from_json(json.loads(sidecar_path(log_path).read_text()))
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        log.warning("ignoring the index of %s: %s", log_path, exc)
        return None
    return info if info.size_bytes == log_path.stat().st_size else None


def recording_info(log_path: str | Path, *, write_back: bool = True) -> RecordingInfo:
    """The index of one log: its sidecar, or a scan (saved as the new sidecar)."""
    path = Path(log_path)
    info = read_sidecar(path)
    if info is not None:
        return info
    info = scan_log(path)
    if write_back:
        try:
            write_sidecar(path, info)
        except OSError as exc:
            log.warning("could not write the index of %s: %s", path, exc)
    return info


def list_recordings(folder: str | Path) -> list[RecordingInfo]:
    """Every log in `folder` (see `is_log_name`), oldest first."""
    root = Path(folder)
    if not root.is_dir():
        return []
    logs = [p for p in root.iterdir() if p.is_file() and is_log_name(p.name)]
    infos = [recording_info(p) for p in logs]
    return sorted(infos, key=lambda i: (i.start_us, i.name))
