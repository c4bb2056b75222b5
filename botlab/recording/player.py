"""Replay a log onto an LCM bus with its original timing (scaled by a speed).

Channels that command the bot (`pacing.COMMAND_CHANNELS`) are never published: they are
dropped and counted. The clock and the sleep are injected, so timing is tested on a fake clock;
`bench/record.py` measures the real lateness.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from botlab.recording.eventlog import EventHeader
from botlab.recording.pacing import ReplayClock, ReplayConfig, is_command_channel
from botlab.recording.timeline import Timeline

log = logging.getLogger(__name__)

Publish = Callable[[str, bytes], None]
MAX_SLEEP_S = 0.1
"""Longest single sleep, s, so a stop request is noticed promptly."""


@dataclass
class ReplayStats:
    """What a replay did.

    Attributes:
        published: Messages published, per channel.
        dropped_commands: Messages not published because they command the bot, per channel.
        passes: Passes through the log started (more than one with `loop`).
        lateness_s: Publication time minus due time of each message, s (kept for the last
            10 000 messages).
    """

    published: dict[str, int] = field(default_factory=dict)
    dropped_commands: dict[str, int] = field(default_factory=dict)
    passes: int = 0
    lateness_s: list[float] = field(default_factory=list)

    def count(self, table: dict[str, int], channel: str) -> None:
        table[channel] = table.get(channel, 0) + 1


class Player:
    """Plays one log; `run()` blocks until the end (or forever with `loop`) or `stop()`.

    Args:
        path: The log, or a `Timeline` of it (kept open: the caller closes it).
        publish: Sends one message (channel, bytes) onto the target bus.
        config: Speed, start, loop.
        clock_s: Monotonic clock, s.
        sleep_s: Sleeps for the given seconds.
    """

    def __init__(
        self,
        path: str | Path | Timeline,
        publish: Publish,
        config: ReplayConfig | None = None,
        *,
        clock_s: Callable[[], float] = time.monotonic,
        sleep_s: Callable[[float], None] = time.sleep,
    ) -> None:
        self._owns_timeline = not isinstance(path, Timeline)
        self.timeline = path if isinstance(path, Timeline) else Timeline(path)
        self.publish = publish
        self.position_us: int | None = None
        """Log time of the last message played (or dropped), µs; None before the first."""
        self.config = config or ReplayConfig()
        self.clock_s = clock_s
        self.sleep_s = sleep_s
        self.stats = ReplayStats()
        self._stop = threading.Event()

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        if self._owns_timeline:
            self.timeline.close()

    def run(self) -> ReplayStats:
        cfg = self.config
        if cfg.start_s > self.timeline.duration_s:
            raise ValueError(
                f"--start {cfg.start_s} s is past the end of the log "
                f"({self.timeline.duration_s:.1f} s)"
            )
        while not self._stop.is_set():
            self.stats.passes += 1
            if cfg.prime and cfg.start_s > 0:
                self._prime()
            self._play_pass()
            if not cfg.loop:
                break
        return self.stats

    def _prime(self) -> None:
        state = self.timeline.state_at(self.config.start_s - 1e-6)
        for message in sorted(state.messages.values(), key=lambda m: m.timestamp_us):
            self._send(message.channel, message.data)

    def _play_pass(self) -> None:
        clock: ReplayClock | None = None
        for header in self.timeline.headers_from(self.config.start_s):
            if self._stop.is_set():
                return
            if clock is None:
                start_us = self.timeline.timestamp_us(self.config.start_s)
                clock = ReplayClock(start_us, self.clock_s(), self.config.speed)
            due_s = clock.due_s(header.timestamp_us)
            self._wait_until(due_s)
            if self._stop.is_set():
                return
            self._emit(header, due_s)

    def _wait_until(self, due_s: float) -> None:
        while not self._stop.is_set():
            remaining = due_s - self.clock_s()
            if remaining <= 0:
                return
            self.sleep_s(min(remaining, MAX_SLEEP_S))

    def _emit(self, header: EventHeader, due_s: float) -> None:
        self.position_us = header.timestamp_us
        if is_command_channel(header.channel):
            self.stats.count(self.stats.dropped_commands, header.channel)
            return
        self._send(header.channel, self.timeline.read(header).data)
        lateness = self.stats.lateness_s
        lateness.append(self.clock_s() - due_s)
        if len(lateness) > 20_000:
            del lateness[:10_000]

    def _send(self, channel: str, data: bytes) -> None:
        if is_command_channel(channel):
            self.stats.count(self.stats.dropped_commands, channel)
            return
        self.publish(channel, data)
        self.stats.count(self.stats.published, channel)
