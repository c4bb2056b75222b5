"""A SLAM run written as an LCM event log: SLAM_POSE per scan, SLAM_MAP keyframes.

`botlab slam run LOG --lcm-out RUN.lcm` writes what the SLAM node would have published, on
the same channels and types: one SLAM_POSE per scan and a SLAM_MAP every `map_every_s` of
scan time (and after the last scan), the map merged to the node's published cell size. Event
times are those of the source log: for an LCM log, the receive time of the scan each output
came from (plus 1 µs, so that a merge puts it right after its scan); for other logs, the scan
time. Merged with its source (`botlab.recording.merge`), such a run is a recording with maps
that the dashboard replays and seeks (keyframes for logs that had no SLAM_MAP) and that the
comparison view sets beside the original.

Pure: file reads and writes, no LCM.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path

from botlab import channels as ch
from botlab import codec
from botlab.recording.eventlog import EventLogReader, EventLogWriter
from botlab.types import OccupancyGrid, Pose2D

_UTIME = struct.Struct(">q")
"""lidar_t's first field (after the 8-byte fingerprint): utime, µs."""


def scan_receive_times(log_path: str | Path, channel: str = ch.LIDAR) -> dict[int, int]:
    """Per scan message time (µs, `lidar_t.utime`), its receive time in an LCM log (µs)."""
    times: dict[int, int] = {}
    with EventLogReader(log_path) as reader:
        for header in reader.headers():
            if header.channel == channel and header.data_size >= 16:
                head = reader.read_data(header)[:16]
                times.setdefault(_UTIME.unpack_from(head, 8)[0], header.timestamp_us)
    return times


class RunLogWriter:
    """Writes the outputs of one SLAM run as they come.

    Args:
        path: The LCM log to create (it must not exist).
        receive_us: Log time of the scan of message time t (s), µs.
        map_every_s: Scan time between two SLAM_MAP keyframes, s.
    """

    def __init__(
        self, path: str | Path, receive_us: Callable[[float], int], map_every_s: float = 1.0
    ) -> None:
        if not map_every_s > 0:
            raise ValueError("map_every_s must be positive")
        self._file = Path(path).open("xb")  # noqa: SIM115 (closed by close())
        self._writer = EventLogWriter(self._file)
        self.receive_us, self.map_every_s = receive_us, map_every_s
        self._next_map_s: float | None = None
        self.poses = 0
        self.maps = 0

    def add(self, scan_t_s: float, pose: Pose2D, grid: Callable[[], OccupancyGrid]) -> None:
        """The pose of the scan at `scan_t_s`; `grid()` is called when a keyframe is due."""
        stamp = self.receive_us(scan_t_s) + 1
        self._writer.write(stamp, ch.SLAM_POSE, codec.POSE.encode(pose))
        self.poses += 1
        if self._next_map_s is None or scan_t_s >= self._next_map_s:
            self._write_map(stamp + 1, grid())
            self._next_map_s = scan_t_s + self.map_every_s

    def close(self, last_t_s: float | None, grid: OccupancyGrid | None) -> None:
        """The final map (after the last scan at `last_t_s`), then close the log."""
        if last_t_s is not None and grid is not None:
            self._write_map(self.receive_us(last_t_s) + 2, grid)
        self._writer.close()

    def _write_map(self, stamp_us: int, grid: OccupancyGrid) -> None:
        self._writer.write(stamp_us, ch.SLAM_MAP, codec.GRID.encode(grid))
        self.maps += 1


def receive_clock(log_path: str | Path | None) -> Callable[[float], int]:
    """The `receive_us` of a run on `log_path`: its LCM receive times (an LCM log), else the
    scan time itself (a `.dat` or CARMEN log, which has no receive times)."""
    if log_path is None:
        return lambda t_s: round(t_s * 1e6)
    times = scan_receive_times(log_path)

    def receive_us(t_s: float) -> int:
        utime = round(t_s * 1e6)  # µs -> s -> µs may be 1 off for epoch times
        for candidate in (utime, utime - 1, utime + 1):
            if candidate in times:
                return times[candidate]
        return utime

    return receive_us
