"""Merge two event logs by receive time, the overlay's channels replacing the base's.

A SLAM run on a recording (`botlab slam run LOG --lcm-out RUN.lcm`) merged into the recording
gives a recording whose SLAM_POSE and SLAM_MAP are the run's, everything else the original's:
the dashboard replays and seeks it like any other, and its maps are the keyframes a recording
without SLAM_MAP lacked. Pure: file reads and writes.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from botlab.recording.eventlog import EventHeader, EventLogReader, EventLogWriter


@dataclass(frozen=True)
class MergeResult:
    """What a merge wrote.

    Attributes:
        events: Events written.
        from_base: Of them, from the base log.
        replaced: Base events left out because the overlay carries their channel.
    """

    events: int
    from_base: int
    replaced: int


def merge_logs(
    base: str | Path, overlay: str | Path, out: str | Path, *, replace: frozenset[str] | None = None
) -> MergeResult:
    """Write `out`: the events of both logs in receive-time order (ties: base first), without
    the base's events on `replace` channels (default: every channel the overlay has).

    Raises:
        FileExistsError: when `out` exists.
    """
    with EventLogReader(base) as base_reader, EventLogReader(overlay) as overlay_reader:
        base_headers = sorted(base_reader.headers(), key=lambda h: h.timestamp_us)
        overlay_headers = sorted(overlay_reader.headers(), key=lambda h: h.timestamp_us)
        dropped = replace if replace is not None else {h.channel for h in overlay_headers}
        kept = [h for h in base_headers if h.channel not in dropped]
        streams = (
            _tagged(kept, 0, base_reader),
            _tagged(overlay_headers, 1, overlay_reader),
        )
        events = 0
        with Path(out).open("xb") as file:
            writer = EventLogWriter(file)
            for _stamp, _rank, header, reader in heapq.merge(*streams, key=lambda e: e[:2]):
                writer.write(header.timestamp_us, header.channel, reader.read_data(header))
                events += 1
            writer.close()
    return MergeResult(events, len(kept), len(base_headers) - len(kept))


def _tagged(
    headers: list[EventHeader], rank: int, reader: EventLogReader
) -> Iterator[tuple[int, int, EventHeader, EventLogReader]]:
    for header in headers:
        yield header.timestamp_us, rank, header, reader
