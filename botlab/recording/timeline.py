"""A log indexed by time: the state at any moment, for seeking and scrubbing.

`state_at(t_s)` gives, for a time t after the log's start, the latest message of every
channel at or before t (so the map is the last SLAM_MAP recorded before t: seeking backwards
restores that moment's map), the latest scan, and each trajectory (SLAM, odometry, truth) up
to t. Times are log (receive) times; message time stamps are inside the messages.

The index holds only event headers (offsets and times); messages are read from the file when
asked for, so opening a long log costs its headers, not its bytes. Pure: file reads, no LCM.
"""

from __future__ import annotations

import bisect
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from botlab import channels as ch
from botlab.codec import GRID, SCAN, Codec, us_to_s
from botlab.recording.eventlog import EventHeader, EventLogReader
from botlab.types import FloatArray, LidarScan, OccupancyGrid
from lcmtypes import pose2D_t

T = TypeVar("T")

TRAJECTORY_CHANNELS: tuple[str, ...] = (ch.SLAM_POSE, ch.MBOT_ODOMETRY, ch.TRUE_POSE)

_POSE_RECORD = np.dtype(
    [("fingerprint", "S8"), ("utime", ">i8"), ("x", ">f4"), ("y", ">f4"), ("theta", ">f4")]
)


@dataclass(frozen=True)
class TimedMessage:
    """One recorded message: channel, receive time (µs since the epoch) and bytes."""

    channel: str
    timestamp_us: int
    data: bytes


@dataclass(frozen=True)
class TimelineState:
    """The recorded state at one time.

    Attributes:
        t_s: The time asked for, s after the log's start.
        timestamp_us: The same as a log time, µs since the epoch.
        messages: The latest message of each channel at or before that time.
        scan: The latest LIDAR scan, decoded (None: none yet, or undecodable).
        grid: The latest SLAM_MAP, decoded (None: none yet, or undecodable).
        trajectories: Per pose channel, (N, 4) rows of (message time s, x m, y m, theta rad)
            of every pose received up to then.
    """

    t_s: float
    timestamp_us: int
    messages: dict[str, TimedMessage]
    scan: LidarScan | None
    grid: OccupancyGrid | None
    trajectories: dict[str, FloatArray] = field(default_factory=dict)


class _ChannelIndex:
    def __init__(self, headers: list[EventHeader]) -> None:
        ordered = sorted(headers, key=lambda h: h.timestamp_us)
        self.headers = ordered
        self.times_us = [h.timestamp_us for h in ordered]

    def latest_at(self, timestamp_us: int) -> EventHeader | None:
        k = bisect.bisect_right(self.times_us, timestamp_us)
        return self.headers[k - 1] if k else None


class Timeline:
    """Seekable view of one event log.

    Args:
        path: The log file (kept open until `close()`).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._reader = EventLogReader(self.path)
        self.headers: list[EventHeader] = list(self._reader.headers())
        by_channel: dict[str, list[EventHeader]] = {}
        for header in self.headers:
            by_channel.setdefault(header.channel, []).append(header)
        self._channels = {name: _ChannelIndex(hs) for name, hs in by_channel.items()}
        times = [h.timestamp_us for h in self.headers]
        self.start_us = min(times, default=0)
        self.end_us = max(times, default=0)
        self._times_sorted = sorted(range(len(self.headers)), key=lambda i: times[i])
        self._sorted_times_us = [times[i] for i in self._times_sorted]
        self._trajectories: dict[str, tuple[npt.NDArray[np.int64], FloatArray]] | None = None
        self.undecodable: dict[str, int] = {}

    def __enter__(self) -> Timeline:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._reader.close()

    @property
    def duration_s(self) -> float:
        return us_to_s(self.end_us - self.start_us)

    @property
    def channels(self) -> list[str]:
        return sorted(self._channels)

    def timestamp_us(self, t_s: float) -> int:
        """Log time of `t_s` seconds after the start, µs."""
        return self.start_us + round(t_s * 1e6)

    def read(self, header: EventHeader) -> TimedMessage:
        return TimedMessage(header.channel, header.timestamp_us, self._reader.read_data(header))

    def first_us(self, channel: str) -> int | None:
        """Receive time of the first event on `channel` (None: no such channel)."""
        index = self._channels.get(channel)
        return index.times_us[0] if index else None

    def latest(self, channel: str, t_s: float) -> TimedMessage | None:
        """The last message on `channel` at or before `t_s` (None: none yet)."""
        index = self._channels.get(channel)
        header = index.latest_at(self.timestamp_us(t_s)) if index else None
        return self.read(header) if header is not None else None

    def headers_from(self, t_s: float) -> Iterator[EventHeader]:
        """Every event at or after `t_s`, in time order."""
        start = self.timestamp_us(t_s)
        times = self._sorted_times_us
        for k in range(bisect.bisect_left(times, start), len(times)):
            yield self.headers[self._times_sorted[k]]

    def last_headers(self, channel: str, t_s: float, count: int) -> list[EventHeader]:
        """The last `count` events on `channel` at or before `t_s`, oldest first."""
        index = self._channels.get(channel)
        if index is None or count <= 0:
            return []
        k = bisect.bisect_right(index.times_us, self.timestamp_us(t_s))
        return index.headers[max(0, k - count) : k]

    def trajectory_arrays(self) -> dict[str, tuple[npt.NDArray[np.int64], FloatArray]]:
        """Per pose channel (`TRAJECTORY_CHANNELS`): receive times (N,) µs and (N, 4) rows of
        (message time s, x m, y m, theta rad), in receive-time order; decoded once."""
        return self._trajectory_arrays()

    def state_at(self, t_s: float) -> TimelineState:
        """The recorded state at `t_s` seconds after the log's start (see the module doc)."""
        stamp = self.timestamp_us(t_s)
        messages: dict[str, TimedMessage] = {}
        for name, index in self._channels.items():
            header = index.latest_at(stamp)
            if header is not None:
                messages[name] = self.read(header)
        trajectories = {}
        for name, (times_us, poses) in self._trajectory_arrays().items():
            trajectories[name] = poses[: int(np.searchsorted(times_us, stamp, side="right"))]
        return TimelineState(
            t_s=t_s,
            timestamp_us=stamp,
            messages=messages,
            scan=self._decode(messages.get(ch.LIDAR), SCAN),
            grid=self._decode(messages.get(ch.SLAM_MAP), GRID),
            trajectories=trajectories,
        )

    def _count_bad(self, channel: str) -> None:
        self.undecodable[channel] = self.undecodable.get(channel, 0) + 1

    def _decode(self, message: TimedMessage | None, decoder: Codec[T]) -> T | None:
        """The message as its dataclass; None when there is none or it does not decode."""
        if message is None:
            return None
        try:
            return decoder.decode(message.data)
        except (ValueError, struct.error):
            self._count_bad(message.channel)
            return None

    def _trajectory_arrays(self) -> dict[str, tuple[npt.NDArray[np.int64], FloatArray]]:
        """Per pose channel: receive times (µs) and (N, 4) poses, decoded once, vectorized."""
        if self._trajectories is not None:
            return self._trajectories
        fingerprint = pose2D_t._get_packed_fingerprint()
        result: dict[str, tuple[npt.NDArray[np.int64], FloatArray]] = {}
        for name in TRAJECTORY_CHANNELS:
            index = self._channels.get(name)
            if index is None:
                continue
            good = [h for h in index.headers if h.data_size == _POSE_RECORD.itemsize]
            blob = b"".join(self._reader.read_data(h) for h in good)
            records = np.frombuffer(blob, dtype=_POSE_RECORD)
            keep = records["fingerprint"] == fingerprint
            bad = len(index.headers) - int(keep.sum())
            if bad:
                self.undecodable[name] = self.undecodable.get(name, 0) + bad
            records = records[keep]
            poses = np.column_stack(
                [
                    records["utime"].astype(np.float64) / 1e6,
                    records["x"].astype(np.float64),
                    records["y"].astype(np.float64),
                    records["theta"].astype(np.float64),
                ]
            ).reshape(-1, 4)
            times_us = np.array([h.timestamp_us for h in good], dtype=np.int64)[keep]
            result[name] = (times_us, poses)
        self._trajectories = result
        return result
