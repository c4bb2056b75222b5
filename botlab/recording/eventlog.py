"""The LCM event log format (what `lcm-logger` writes and `lcm-logplayer` reads), pure Python.

Each event is a 28-byte big-endian header (sync word 0xEDA1DA01, int64 event number, int64
timestamp in µs since the Unix epoch, int32 channel length, int32 data length), the channel
name and the message bytes. `lcm.EventLog` can neither flush nor skip the bytes of an event, so
the recorder writes with `EventLogWriter` (flushed as it goes: a crash loses only what was not
yet flushed) and the index and timeline read headers with `EventLogReader` (seeking over the
data). Both are tested against `lcm.EventLog` and `lcm-logplayer`.

A reader tolerates what a crash leaves: a truncated last event is ignored (counted in
`truncated_bytes`), and garbage between events is skipped up to the next sync word
(counted in `skipped_bytes`), as LCM's own reader does.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

SYNC_WORD = 0xEDA1DA01
SYNC_BYTES = struct.pack(">I", SYNC_WORD)
HEADER = struct.Struct(">Iqqii")
MAX_CHANNEL_BYTES = 255
"""Longest channel name accepted when reading (LCM limits names to 63 characters)."""
MAX_EVENT_BYTES = 1 << 30
"""Largest message accepted when reading; anything larger is taken for corruption."""
_RESYNC_CHUNK = 1 << 16
_READ_AHEAD = 1 << 16


@dataclass(frozen=True)
class EventHeader:
    """Where one event is and what it holds, without its bytes.

    Attributes:
        offset: Byte offset of the event's sync word in the file.
        eventnum: Event number as written.
        timestamp_us: Receive time, µs since the Unix epoch.
        channel: LCM channel name.
        data_size: Size of the message, bytes.
    """

    offset: int
    eventnum: int
    timestamp_us: int
    channel: str
    data_size: int

    @property
    def data_offset(self) -> int:
        return self.offset + HEADER.size + len(self.channel.encode())

    @property
    def end(self) -> int:
        return self.data_offset + self.data_size


@dataclass(frozen=True)
class LogEvent:
    """One event with its message bytes."""

    header: EventHeader
    data: bytes

    @property
    def channel(self) -> str:
        return self.header.channel

    @property
    def timestamp_us(self) -> int:
        return self.header.timestamp_us


def encode_event(eventnum: int, timestamp_us: int, channel: str, data: bytes) -> bytes:
    """The bytes of one event.

    Raises:
        ValueError: for an empty or over-long channel name.
    """
    name = channel.encode()
    if not 0 < len(name) <= MAX_CHANNEL_BYTES:
        raise ValueError(f"channel name of {len(name)} bytes (1 to {MAX_CHANNEL_BYTES})")
    return HEADER.pack(SYNC_WORD, eventnum, timestamp_us, len(name), len(data)) + name + data


class EventLogWriter:
    """Appends events to a binary file; `flush()` hands them to the OS.

    Args:
        file: An open binary file, positioned where events go (a new file: at 0).
    """

    def __init__(self, file: BinaryIO) -> None:
        self._file = file
        self.events = 0
        self.size_bytes = file.tell()

    def write(self, timestamp_us: int, channel: str, data: bytes) -> int:
        """Write one event; returns its size in bytes."""
        record = encode_event(self.events, timestamp_us, channel, data)
        self._file.write(record)
        self.events += 1
        self.size_bytes += len(record)
        return len(record)

    def flush(self, *, fsync: bool = False) -> None:
        """Hand buffered events to the OS (they survive a crash of this process); `fsync`
        also waits for the disk (they survive a power cut)."""
        self._file.flush()
        if fsync:
            os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.flush()
        self._file.close()


def write_log(path: str | Path, events: list[tuple[int, str, bytes]]) -> None:
    """The log `path` (written over) of `events` (receive time µs, channel, bytes), in
    receive-time order."""
    with Path(path).open("wb") as file:
        writer = EventLogWriter(file)
        for timestamp_us, channel, data in sorted(events, key=lambda e: e[0]):
            writer.write(timestamp_us, channel, data)
        writer.flush()


class EventLogReader:
    """Reads an event log: headers alone (cheap) or with data, and single events by offset.

    Args:
        path: The log file.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file = self.path.open("rb")
        self.skipped_bytes = 0
        self.truncated_bytes = 0
        self._block = b""
        self._block_start = 0

    def __enter__(self) -> EventLogReader:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._file.close()

    def size(self) -> int:
        return os.fstat(self._file.fileno()).st_size

    def headers(self, start_offset: int = 0) -> Iterator[EventHeader]:
        """Every event's header from `start_offset` on, without reading the messages.

        `skipped_bytes` and `truncated_bytes` count what this pass skipped.
        """
        self.skipped_bytes = self.truncated_bytes = 0
        offset, size = start_offset, self.size()
        while True:
            header = self._header_at(offset, size)
            if header is None:
                return
            yield header
            offset = header.end

    def events(self, start_offset: int = 0) -> Iterator[LogEvent]:
        """Every event with its bytes from `start_offset` on."""
        for header in self.headers(start_offset):
            yield LogEvent(header, self.read_data(header))

    def read_data(self, header: EventHeader) -> bytes:
        """The message bytes of the event `header` describes."""
        return self._read_at(header.data_offset, header.data_size)

    def event_at(self, offset: int) -> LogEvent:
        """The event whose sync word is at `offset`.

        Raises:
            ValueError: if no whole event starts there.
        """
        header = self._parse(offset, self.size())
        if header is None:
            raise ValueError(f"{self.path}: no event at offset {offset}")
        return LogEvent(header, self.read_data(header))

    def _header_at(self, offset: int, size: int) -> EventHeader | None:
        """The first whole event at or after `offset` (of `size` bytes in the file), skipping
        garbage; None at the end."""
        while offset < size:
            header = self._parse(offset, size)
            if header is not None:
                return header
            found = self._find_sync(offset + 1, size)
            if found is None:
                self._file.seek(offset)
                starts_an_event = self._file.read(4) == SYNC_BYTES
                if starts_an_event:
                    self.truncated_bytes += size - offset
                else:
                    self.skipped_bytes += size - offset
                return None
            self.skipped_bytes += found - offset
            offset = found
        return None

    def _read_at(self, offset: int, count: int) -> bytes:
        """`count` bytes at `offset`, from a read-ahead block (a header pass reads the file in
        blocks, not with two system calls per event)."""
        start = offset - self._block_start
        if start >= 0 and start + count <= len(self._block):
            return self._block[start : start + count]
        self._file.seek(offset)
        self._block, self._block_start = self._file.read(max(count, _READ_AHEAD)), offset
        return self._block[:count]

    def _parse(self, offset: int, size: int) -> EventHeader | None:
        raw = self._read_at(offset, HEADER.size)
        if len(raw) < HEADER.size:
            return None
        sync, eventnum, timestamp_us, channel_len, data_len = HEADER.unpack(raw)
        if sync != SYNC_WORD or not 0 < channel_len <= MAX_CHANNEL_BYTES:
            return None
        if not 0 <= data_len <= MAX_EVENT_BYTES:
            return None
        name = self._read_at(offset + HEADER.size, channel_len)
        if len(name) < channel_len or offset + HEADER.size + channel_len + data_len > size:
            return None
        try:
            channel = name.decode()
        except UnicodeDecodeError:
            return None
        return EventHeader(offset, eventnum, timestamp_us, channel, data_len)

    def _find_sync(self, start: int, size: int) -> int | None:
        position = start
        while position < size:
            self._file.seek(position)
            chunk = self._file.read(_RESYNC_CHUNK + 3)
            found = chunk.find(SYNC_BYTES)
            if found >= 0:
                return position + found
            position += _RESYNC_CHUNK
        return None
