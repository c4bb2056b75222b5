"""The recorder: every channel of an LCM bus into an event log, written as it goes.

An LCM thread queues each message with its receive time; a writer thread writes them and
flushes at least every `flush_period_s`, so a crash (even `kill -9`) loses at most that much.
A size cap stops recording cleanly: the event that would cross it is not written, the log is
closed and its index sidecar written, and `status().stop_reason` says "size cap".
"""

from __future__ import annotations

import logging
import re
import shutil
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from botlab.bus import Bus
from botlab.channels import DEFAULT_LCM_URL
from botlab.recording.catalog import write_sidecar
from botlab.recording.eventlog import HEADER, EventLogWriter
from botlab.recording.index import IndexBuilder, RecordingInfo

log = logging.getLogger(__name__)

STOPPED = "stopped"
SIZE_CAP = "size cap"
WRITE_ERROR = "write error"


@dataclass(frozen=True)
class RecorderConfig:
    """How the recorder records.

    Attributes:
        channels_regex: Channels to record (an LCM regex; ".*" is every channel).
        max_bytes: Largest log file, bytes; recording stops cleanly before crossing it
            (None: no cap).
        flush_period_s: Longest time a message waits before it is handed to the OS, s.
        queue_max_bytes: Messages waiting to be written, bytes; beyond it new messages are
            dropped and counted (a disk far slower than the bus).
        min_free_bytes: Stop when the disk has less free space than this, bytes.
        lcm_queue_messages: Messages LCM holds for the recorder while its thread is busy
            (LCM's default of 30 loses messages when the process is loaded).
    """

    channels_regex: str = ".*"
    max_bytes: int | None = None
    flush_period_s: float = 0.1
    queue_max_bytes: int = 64 * 1024 * 1024
    min_free_bytes: int = 64 * 1024 * 1024
    lcm_queue_messages: int = 20_000

    def __post_init__(self) -> None:
        re.compile(self.channels_regex)
        if self.max_bytes is not None and self.max_bytes <= 0:
            raise ValueError("max_bytes must be positive")
        if not self.flush_period_s > 0:
            raise ValueError("flush_period_s must be positive")


@dataclass(frozen=True)
class RecorderStatus:
    """What a recorder is doing.

    Attributes:
        path: The log file.
        recording: True until stopped (by `stop()`, the size cap or a write error).
        started_at_s: Wall time recording started, s since the Unix epoch.
        duration_s: Time recorded so far (or in all, once stopped), s.
        size_bytes: Bytes written to the log.
        messages: Messages written, per channel.
        dropped: Messages not written because the write queue was full.
        stop_reason: Why recording stopped (None while recording).
        disk_free_bytes: Free space on the log's file system, bytes.
        disk_total_bytes: Size of that file system, bytes.
        max_bytes: The size cap, bytes (None: none).
    """

    path: str
    recording: bool
    started_at_s: float
    duration_s: float
    size_bytes: int
    messages: dict[str, int]
    dropped: int
    stop_reason: str | None
    disk_free_bytes: int
    disk_total_bytes: int
    max_bytes: int | None


class Recorder:
    """Records an LCM bus into an event log until stopped.

    Args:
        path: The log to create (it must not exist).
        lcm_url: The bus to record (the recorder opens its own LCM handle on it).
        config: What to record and the limits.
        clock_s: Wall clock, s since the Unix epoch (log timestamps are receive times on it).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        lcm_url: str = DEFAULT_LCM_URL,
        config: RecorderConfig | None = None,
        clock_s: Callable[[], float] = time.time,
    ) -> None:
        self.path = Path(path)
        self.lcm_url = lcm_url
        self.config = config or RecorderConfig()
        self._clock_s = clock_s
        self._queue: deque[tuple[int, str, bytes]] = deque()
        self._queued_bytes = 0
        self._wake = threading.Condition()
        self._stop = threading.Event()
        self._index = IndexBuilder()
        self._index_lock = threading.Lock()
        self._writer: EventLogWriter | None = None
        self._bus: Bus | None = None
        self._thread: threading.Thread | None = None
        self._started_at_s = 0.0
        self._stopped_at_s: float | None = None
        self._stop_reason: str | None = None
        self._dropped = 0
        self._info: RecordingInfo | None = None

    # -- control ------------------------------------------------------------------------------
    def start(self) -> None:
        """Create the log and start recording.

        Raises:
            FileExistsError: when the log already exists.
            RuntimeError: when the bus cannot be opened, or when already started.
        """
        if self._thread is not None:
            raise RuntimeError("recorder already started")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        file = self.path.open("xb")
        self._writer = EventLogWriter(file)
        try:
            self._bus = Bus(self.lcm_url)
        except RuntimeError:
            self._writer.close()
            self.path.unlink()
            raise
        self._started_at_s = self._clock_s()
        self._bus.subscribe_raw(
            self.config.channels_regex,
            self._on_message,
            queue_capacity=self.config.lcm_queue_messages,
        )
        self._thread = threading.Thread(target=self._write_loop, name="recorder", daemon=True)
        self._thread.start()
        self._bus.start()
        log.info("recording %s from %s", self.path, self.lcm_url)

    def stop(self, reason: str = STOPPED) -> RecordingInfo:
        """Stop, close the log and write its index sidecar; returns the index."""
        if self._stop_reason is None:
            self._stop_reason = reason
        self._stop.set()
        with self._wake:
            self._wake.notify()
        if self._thread is not None:
            self._thread.join()
        assert self._info is not None, "stop() before start()"
        return self._info

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until recording stops by itself (size cap, write error); True if it did."""
        return self._stop.wait(timeout_s)

    @property
    def recording(self) -> bool:
        return self._thread is not None and self._info is None

    def status(self) -> RecorderStatus:
        end_s = self._stopped_at_s if self._stopped_at_s is not None else self._clock_s()
        folder = self.path.parent if self.path.parent.exists() else Path(".")
        disk = shutil.disk_usage(folder)
        return RecorderStatus(
            path=str(self.path),
            recording=self.recording,
            started_at_s=self._started_at_s,
            duration_s=max(0.0, end_s - self._started_at_s) if self._started_at_s else 0.0,
            size_bytes=self._writer.size_bytes if self._writer else 0,
            messages=self._messages(),
            dropped=self._dropped,
            stop_reason=self._stop_reason if self._info is not None else None,
            disk_free_bytes=disk.free,
            disk_total_bytes=disk.total,
            max_bytes=self.config.max_bytes,
        )

    def _messages(self) -> dict[str, int]:
        with self._index_lock:
            return dict(sorted(self._index.messages().items()))

    # -- LCM thread ---------------------------------------------------------------------------
    def _on_message(self, channel: str, data: bytes) -> None:
        if self._stop.is_set():
            return
        timestamp_us = round(self._clock_s() * 1e6)
        with self._wake:
            if self._queued_bytes + len(data) > self.config.queue_max_bytes:
                self._dropped += 1
                return
            self._queue.append((timestamp_us, channel, data))
            self._queued_bytes += len(data)
            self._wake.notify()

    # -- writer thread ------------------------------------------------------------------------
    def _write_loop(self) -> None:
        writer = self._writer
        assert writer is not None
        next_flush = time.monotonic() + self.config.flush_period_s
        try:
            while not self._stop.is_set():
                with self._wake:
                    if not self._queue:
                        self._wake.wait(max(0.0, next_flush - time.monotonic()))
                    batch = list(self._queue)
                    self._queue.clear()
                    self._queued_bytes = 0
                self._write_batch(writer, batch)
                if time.monotonic() >= next_flush:
                    writer.flush()
                    next_flush = time.monotonic() + self.config.flush_period_s
                    self._check_disk()
            if self._stop_reason in (STOPPED, None):
                with self._wake:
                    rest = list(self._queue)
                    self._queue.clear()
                self._write_batch(writer, rest)
        except OSError as exc:
            log.error("recording %s failed: %s", self.path, exc)
            self._stop_reason = WRITE_ERROR
        finally:
            self._finish(writer)

    def _write_batch(self, writer: EventLogWriter, batch: list[tuple[int, str, bytes]]) -> None:
        cap = self.config.max_bytes
        for timestamp_us, channel, data in batch:
            size = HEADER.size + len(channel.encode()) + len(data)
            if cap is not None and writer.size_bytes + size > cap:
                self._halt(SIZE_CAP)
                return
            writer.write(timestamp_us, channel, data)
            with self._index_lock:
                self._index.add(channel, timestamp_us, len(data))

    def _check_disk(self) -> None:
        if shutil.disk_usage(self.path.parent).free < self.config.min_free_bytes:
            log.error("disk almost full: recording %s stops", self.path)
            self._halt("disk full")

    def _halt(self, reason: str) -> None:
        if self._stop_reason is None:
            self._stop_reason = reason
        self._stop.set()

    def _finish(self, writer: EventLogWriter) -> None:
        if self._bus is not None:
            self._bus.stop()
        try:
            writer.close()
        except OSError as exc:
            log.error("closing %s failed: %s", self.path, exc)
        self._stopped_at_s = self._clock_s()
        reason = self._stop_reason or STOPPED
        info = self._index.build(
            self.path.name,
            writer.size_bytes,
            complete=True,
            stop_reason=reason,
            dropped=self._dropped,
        )
        try:
            write_sidecar(self.path, info)
        except OSError as exc:
            log.error("could not write the index of %s: %s", self.path, exc)
        self._info = info
        self._stop.set()
        log.info(
            "recorded %s: %d messages, %d bytes, %.1f s (%s)",
            self.path,
            info.messages,
            info.size_bytes,
            info.duration_s,
            reason,
        )
