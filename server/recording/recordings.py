"""Recording from the ground station: one `Recorder` at a time into the recordings folder.

`POST /api/recordings` starts and stops it, `GET /api/recordings` lists the folder
(`botlab.recording.catalog`), downloads and deletes go through `path_of`. The folder has a cap
(`Settings.recordings_max_bytes`): a recording is started with what is left of it as its size
cap, so the recorder stops cleanly (log closed, index written) before the folder would pass it,
and an alert says so; none starts once the cap is reached. The recorder's own limits (disk
almost full, a write error) stop it the same way, with an alert.

The recorder opens its own LCM handle on the bot's bus (the server's bus and state are not
involved), so recording works the same in the live and the replay view. Its state goes to
every dashboard as the `recording` frame (`RecordingFrame`), every second while it records.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import re
import shutil
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from botlab.recording.catalog import is_log_name, list_recordings, sidecar_path
from botlab.recording.index import RecordingInfo
from botlab.recording.recorder import STOPPED, Recorder, RecorderConfig, RecorderStatus
from server.core.errors import ServiceError
from server.model.alerts import AlertLevel
from server.station.state import GroundState
from server.wire.protocol import RecordingFrame

log = logging.getLogger(__name__)

NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]{0,120}$")
"""A recording's file name: letters, digits, `_ . + -`, no path."""
MIN_RECORDING_BYTES = 1024 * 1024
"""No recording starts with less than this left under the folder's cap, bytes."""
SIDECAR_RESERVE_BYTES = 256 * 1024
"""Kept free under the cap for the index sidecar written when a recording closes, bytes."""
TICK_PERIOD_S = 1.0
ALERT_KEY = "recording"
RUN_SUFFIX = ".run.json"
"""Beside a recording made by a SLAM run (`server.recording.slam_runs`): what it was run on and
how."""


def run_info_path(recording: Path) -> Path:
    """The SLAM run description beside `recording` (there only for a run's recordings)."""
    return recording.with_name(recording.name + RUN_SUFFIX)


class RecordingError(ServiceError):
    """A recording request that cannot be carried out; `status` is the HTTP answer."""


def check_name(name: str) -> str:
    """`name` as a recording's file name (`.lcm` added when it has no log suffix).

    Raises:
        RecordingError: 422 for a name with a path, odd characters or no log suffix.
    """
    if not NAME_PATTERN.match(name):
        raise RecordingError(422, f"bad recording name {name!r}: letters, digits, _ . + - only")
    if not is_log_name(name):
        name += ".lcm"
    return name


@dataclass(frozen=True)
class FolderUsage:
    """The recordings folder's disk use.

    Attributes:
        folder_bytes: Bytes of every file in it.
        cap_bytes: Its cap, bytes.
        disk_free_bytes: Free space on its disk, bytes.
        disk_total_bytes: Size of its disk, bytes.
    """

    folder_bytes: int
    cap_bytes: int
    disk_free_bytes: int
    disk_total_bytes: int


class RecordingService:
    """Starts, stops, lists and deletes the recordings of one folder.

    Args:
        folder: The recordings folder (created on the first recording).
        lcm_url: The bus recorded.
        cap_bytes: The folder's cap, bytes.
        channels_regex: The channels recorded.
        state: Where alerts are raised (the live state).
        publish: Sends the `recording` frame to every client (`Views.publish_fact`).
        clock_s: Wall clock, s (default recording names).
    """

    def __init__(
        self,
        folder: Path,
        lcm_url: str,
        *,
        cap_bytes: int,
        channels_regex: str = ".*",
        state: GroundState,
        publish: Callable[[RecordingFrame], None],
        clock_s: Callable[[], float] = time.time,
    ) -> None:
        self.folder, self.lcm_url, self.cap_bytes = folder, lcm_url, cap_bytes
        self.channels_regex = channels_regex
        self.state, self.publish, self.clock_s = state, publish, clock_s
        self._lock = threading.RLock()
        self._recorder: Recorder | None = None
        self._finished: RecorderStatus | None = None

    # -- control ------------------------------------------------------------------------------

    def start(self, name: str | None = None) -> RecorderStatus:
        """Start recording into `name` (default `rec-YYYYMMDD-HHMMSS.lcm`).

        Raises:
            RecordingError: 409 while recording or when the name is taken, 507 when the
                folder's cap is reached, 503 when the bus cannot be opened, 422 for a bad name.
        """
        with self._lock:
            if self.recording:
                raise RecordingError(409, f"already recording {self._current_name()}")
            stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(self.clock_s()))
            path = self.folder / check_name(name or f"rec-{stamp}.lcm")
            if path.exists():
                raise RecordingError(409, f"a recording named {path.name} exists")
            usage = self.usage()
            left = self.cap_bytes - usage.folder_bytes - SIDECAR_RESERVE_BYTES
            if left < MIN_RECORDING_BYTES:
                raise RecordingError(507, self._full_message())
            config = RecorderConfig(channels_regex=self.channels_regex, max_bytes=left)
            needed = config.min_free_bytes + MIN_RECORDING_BYTES
            if usage.disk_free_bytes < needed:
                # the recorder would stop at once (200, then an immediate stop): say so now
                free_mib, needed_mib = usage.disk_free_bytes / 2**20, needed / 2**20
                raise RecordingError(
                    507,
                    f"the disk of {self.folder} has {free_mib:.0f} MiB free; a recording "
                    f"needs {needed_mib:.0f} MiB",
                )
            recorder = Recorder(path, lcm_url=self.lcm_url, config=config)
            try:
                recorder.start()
            except RuntimeError as exc:
                raise RecordingError(503, str(exc)) from None
            self._recorder, self._finished = recorder, None
            self.state.clear_alert(ALERT_KEY)
        self._publish()
        return recorder.status()

    def stop(self) -> RecorderStatus:
        """Stop recording; the recording's final status.

        Raises:
            RecordingError: 409 when nothing is being recorded.
        """
        with self._lock:
            recorder = self._recorder
            if recorder is None or not recorder.recording:
                raise RecordingError(409, "not recording")
            recorder.stop(STOPPED)
            status = self._finish()
        self._publish()
        return status

    def close(self) -> None:
        """Stop a running recording (server shutdown)."""
        with self._lock:
            if self.recording:
                self.stop()

    @property
    def recording(self) -> bool:
        with self._lock:
            return self._recorder is not None and self._recorder.recording

    def status(self) -> RecorderStatus | None:
        """The current recording's status, else the last one's (None: none yet)."""
        with self._lock:
            if self._recorder is not None:
                return self._recorder.status()
            return self._finished

    # -- the folder ---------------------------------------------------------------------------

    def recordings(self) -> list[RecordingInfo]:
        """Every finished recording in the folder, oldest first (the one being written is
        in `status()`)."""
        current = self._current_name() if self.recording else None
        return [info for info in list_recordings(self.folder) if info.name != current]

    def path_of(self, name: str) -> Path:
        """The log file of the recording `name`.

        Raises:
            RecordingError: 404 when there is none (or the name is not a log's), 422 for a
                name outside `NAME_PATTERN`.
        """
        if not NAME_PATTERN.match(name):
            raise RecordingError(422, f"bad recording name {name!r}")
        if not is_log_name(name):
            raise RecordingError(404, f"no recording {name!r} (not an LCM log's name)")
        path = self.folder / name
        if not path.is_file():
            raise RecordingError(404, f"no recording {name!r}")
        return path

    def delete(self, name: str) -> None:
        """Delete a recording and its index.

        Raises:
            RecordingError: 404 / 422 as `path_of`, 409 while it is being recorded.
        """
        path = self.path_of(name)
        with self._lock:
            if self.recording and self._current_name() == name:
                raise RecordingError(409, f"{name} is being recorded: stop first")
            path.unlink()
            sidecar_path(path).unlink(missing_ok=True)
            run_info_path(path).unlink(missing_ok=True)
        self._publish()

    def check_room(self, size_bytes: int) -> None:
        """Raise RecordingError 507 when `size_bytes` more would pass the folder's cap."""
        if self.usage().folder_bytes + size_bytes + SIDECAR_RESERVE_BYTES > self.cap_bytes:
            raise RecordingError(507, self._full_message())

    def usage(self) -> FolderUsage:
        """The folder's size against its cap, and its disk's free space."""
        folder_bytes = 0
        if self.folder.is_dir():
            folder_bytes = sum(p.stat().st_size for p in self.folder.iterdir() if p.is_file())
        existing = self.folder if self.folder.is_dir() else _existing_parent(self.folder)
        disk = shutil.disk_usage(existing)
        return FolderUsage(folder_bytes, self.cap_bytes, disk.free, disk.total)

    # -- the frame ----------------------------------------------------------------------------

    def frame(self) -> RecordingFrame:
        """The `recording` frame now."""
        status, usage = self.status(), self.usage()
        frame = RecordingFrame(
            folder_bytes=usage.folder_bytes,
            cap_bytes=usage.cap_bytes,
            disk_free_bytes=usage.disk_free_bytes,
        )
        if status is None:
            return frame
        return dataclasses.replace(
            frame,
            recording=status.recording,
            name=Path(status.path).name,
            duration_s=round(status.duration_s, 3),
            size_bytes=status.size_bytes,
            messages=sum(status.messages.values()),
            dropped=status.dropped,
            stop_reason=status.stop_reason,
        )

    def tick(self) -> None:
        """Notice a recording that stopped by itself (with an alert); send the frame while
        recording."""
        with self._lock:
            recorder = self._recorder
            if recorder is None:
                return
            if not recorder.recording:
                self._finish()
        self._publish()

    async def run_ticker(self) -> None:
        """`tick` every TICK_PERIOD_S forever (cancel the task to stop)."""
        self._publish()
        while True:
            await asyncio.to_thread(self.tick)
            await asyncio.sleep(TICK_PERIOD_S)

    # -- helpers ------------------------------------------------------------------------------

    def _current_name(self) -> str:
        assert self._recorder is not None
        return self._recorder.path.name

    def _finish(self) -> RecorderStatus:
        """Forget the stopped recorder, keep its status, raise an alert if it stopped itself."""
        assert self._recorder is not None
        status = self._recorder.status()
        self._recorder, self._finished = None, status
        name, reason = Path(status.path).name, status.stop_reason or STOPPED
        if reason != STOPPED:
            self._alert(name, reason)
        return status

    def _alert(self, name: str, reason: str) -> None:
        if reason == "size cap":
            level, why = AlertLevel.WARNING, self._full_message()
        elif reason == "disk full":
            level, why = AlertLevel.ERROR, "the disk is almost full"
        else:
            level, why = AlertLevel.ERROR, f"{reason} (see the server's log)"
        message = f"recording {name} stopped: {why}"
        log.warning(message)
        self.state.raise_alert(ALERT_KEY, level, "recorder", message)

    def _full_message(self) -> str:
        used = self.usage().folder_bytes
        return (
            f"the recordings folder holds {used / 1e6:.1f} MB of its cap of "
            f"{self.cap_bytes / 1e6:.1f} MB (recordings_max_bytes): delete recordings to "
            "record again"
        )

    def publish_frame(self) -> None:
        """Send the `recording` frame (the folder changed)."""
        self._publish()

    def _publish(self) -> None:
        try:
            self.publish(self.frame())
        except OSError as exc:  # the folder vanished under us: say so in the log, go on
            log.warning("recording status: %s", exc)


def _existing_parent(path: Path) -> Path:
    for parent in path.parents:
        if parent.is_dir():
            return parent
    return Path(".")
