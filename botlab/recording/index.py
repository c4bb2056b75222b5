"""What a recording holds (time span, size, messages per channel), built from event headers.

Pure: headers in, a `RecordingInfo` out, and its JSON form (the sidecar `LOG.lcm.json`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from botlab.codec import us_to_s
from botlab.recording.eventlog import EventHeader

INDEX_FORMAT = 1


@dataclass(frozen=True)
class ChannelSummary:
    """One channel of a recording.

    Attributes:
        messages: Events on the channel.
        bytes: Message bytes on the channel (headers not counted).
        first_us: Receive time of the first event, µs since the Unix epoch.
        last_us: Receive time of the last event, µs since the Unix epoch.
    """

    messages: int
    bytes: int
    first_us: int
    last_us: int


@dataclass(frozen=True)
class RecordingInfo:
    """A recording's index.

    Attributes:
        name: File name of the log.
        size_bytes: Size of the log file, bytes.
        start_us: Receive time of the first event, µs since the Unix epoch (0 if empty).
        end_us: Receive time of the last event, µs since the Unix epoch (0 if empty).
        channels: Per-channel summary.
        complete: True when the recorder closed the log itself; False when the index was
            rebuilt by scanning (after a crash, for a log from elsewhere, or one still growing).
        stop_reason: Why recording stopped ("stopped", "size cap", ...; "" if unknown).
        dropped: Messages the recorder could not write (queue full).
        skipped_bytes: Garbage between events, skipped while scanning.
        truncated_bytes: An unfinished last event (what a crash leaves), ignored.
    """

    name: str
    size_bytes: int
    start_us: int
    end_us: int
    channels: dict[str, ChannelSummary] = field(default_factory=dict)
    complete: bool = False
    stop_reason: str = ""
    dropped: int = 0
    skipped_bytes: int = 0
    truncated_bytes: int = 0

    @property
    def duration_s(self) -> float:
        return us_to_s(self.end_us - self.start_us)

    @property
    def start_s(self) -> float:
        return us_to_s(self.start_us)

    @property
    def messages(self) -> int:
        return sum(c.messages for c in self.channels.values())

    def messages_per_channel(self) -> dict[str, int]:
        return {name: c.messages for name, c in sorted(self.channels.items())}


class IndexBuilder:
    """Accumulates event headers into a `RecordingInfo`."""

    def __init__(self) -> None:
        self._counts: dict[str, list[int]] = {}
        self.start_us = 0
        self.end_us = 0

    def add(self, channel: str, timestamp_us: int, data_size: int) -> None:
        entry = self._counts.get(channel)
        if entry is None:
            self._counts[channel] = [1, data_size, timestamp_us, timestamp_us]
        else:
            entry[0] += 1
            entry[1] += data_size
            entry[2] = min(entry[2], timestamp_us)
            entry[3] = max(entry[3], timestamp_us)
        if self.start_us == 0 or timestamp_us < self.start_us:
            self.start_us = timestamp_us
        self.end_us = max(self.end_us, timestamp_us)

    def add_headers(self, headers: Iterable[EventHeader]) -> IndexBuilder:
        for h in headers:
            self.add(h.channel, h.timestamp_us, h.data_size)
        return self

    def messages(self) -> dict[str, int]:
        return {name: entry[0] for name, entry in self._counts.items()}

    def build(self, name: str, size_bytes: int, **extra: Any) -> RecordingInfo:
        channels = {n: ChannelSummary(*entry) for n, entry in sorted(self._counts.items())}
        return RecordingInfo(name, size_bytes, self.start_us, self.end_us, channels, **extra)


def info_to_json(info: RecordingInfo) -> dict[str, Any]:
    """The sidecar form: plain JSON with the format number."""
    return {
        "format": INDEX_FORMAT,
        "name": info.name,
        "size_bytes": info.size_bytes,
        "start_us": info.start_us,
        "end_us": info.end_us,
        "duration_s": round(info.duration_s, 6),
        "complete": info.complete,
        "stop_reason": info.stop_reason,
        "dropped": info.dropped,
        "skipped_bytes": info.skipped_bytes,
        "truncated_bytes": info.truncated_bytes,
        "channels": {
            name: {
                "messages": c.messages,
                "bytes": c.bytes,
                "first_us": c.first_us,
                "last_us": c.last_us,
            }
            for name, c in info.channels.items()
        },
    }


def info_from_json(value: Any) -> RecordingInfo:
    """Read a sidecar.

    Raises:
        ValueError: for another format or a malformed document.
    """
    if not isinstance(value, dict) or value.get("format") != INDEX_FORMAT:
        raise ValueError("not a recording index of format 1")
    try:
        channels = {
            str(name): ChannelSummary(
                int(c["messages"]), int(c["bytes"]), int(c["first_us"]), int(c["last_us"])
            )
            for name, c in dict(value["channels"]).items()
        }
        return RecordingInfo(
            name=str(value["name"]),
            size_bytes=int(value["size_bytes"]),
            start_us=int(value["start_us"]),
            end_us=int(value["end_us"]),
            channels=channels,
            complete=bool(value["complete"]),
            stop_reason=str(value.get("stop_reason", "")),
            dropped=int(value.get("dropped", 0)),
            skipped_bytes=int(value.get("skipped_bytes", 0)),
            truncated_bytes=int(value.get("truncated_bytes", 0)),
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"malformed recording index: {exc}") from exc
