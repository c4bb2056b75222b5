"""SLAM state that survives the SLAM process: checkpoints, resuming them, relocating the pose.

A checkpoint (`SlamSnapshot`) holds the mode, the map file a localization run uses, the pose
at the last processed scan, the odometry at that scan (the anchor: a resumed SLAM predicts
from it with the odometry that arrives after the restart, so a robot that kept driving while
SLAM was down is found where odometry carried it, then matched on the kept map), and the
back end's own arrays. `write` is atomic (a temporary file in the same folder, fsync, rename,
fsync of the folder): a kill -9 at any moment leaves the previous checkpoint or the new one,
never a torn file.

Back ends: a back end offering `checkpoint_state()` / `restore_state(...)` (the pose-graph
back end: keyframes, scans, constraints) is saved exactly as it says. `CoreSlam` (the seed's
grid SLAM) is saved here: its uint16 map, exactly. Any other back end falls back to its
occupancy grid, reloaded with `reset(grid=...)`.

`relocate` puts the pose somewhere on the current map without clearing it (*Set pose*).
Pure: no files except `write` / `read`, no clock (times are passed in).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
import threading
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from botlab.types import OccupancyGrid, Pose2D
from server.slam.config import SlamMode
from server.slam.grid import UNKNOWN, CoreMap
from server.slam.slam import CoreSlam

FORMAT = 1
"""Checkpoint format version (a file of another version is refused, not misread)."""

Arrays = dict[str, npt.NDArray[Any]]


@runtime_checkable
class Checkpointable(Protocol):
    """What a SLAM back end offers to be checkpointed exactly (the pose-graph back end)."""

    def checkpoint_state(self) -> Arrays:
        """Everything needed to go on: map, keyframes, constraints, as named arrays."""
        ...

    def restore_state(
        self, arrays: Arrays, pose: Pose2D, odom: Pose2D | None, last_scan_t: float
    ) -> None:
        """Go on from `arrays`, at `pose`, predicting from odometry `odom`."""
        ...


@dataclass(frozen=True)
class SlamSnapshot:
    """One checkpoint.

    Attributes:
        mode: SLAM's mode.
        map_path: The map file a localization run was given ("" for none).
        pose: SLAM's pose at the last processed scan (map frame; t = the scan's time, s).
        odom: Odometry at that scan (odometry frame), None before any.
        last_scan_t: Time of the last processed scan, s (bot clock).
        backend: "rmhc" (CoreSlam), "state" (a `Checkpointable`) or "grid" (fallback).
        arrays: The back end's arrays.
        saved_s: Wall time of the snapshot, s.
    """

    mode: SlamMode
    map_path: str
    pose: Pose2D
    odom: Pose2D | None
    last_scan_t: float
    backend: str
    arrays: Arrays = field(repr=False)
    saved_s: float = 0.0

    def known_cells(self) -> int:
        """Cells the map knows (not unknown), as the published grid counts them."""
        if self.backend == "rmhc":
            return int(np.count_nonzero(self.arrays["values"] != UNKNOWN))
        if "cells" in self.arrays:
            return int(np.count_nonzero(self.arrays["cells"]))
        return -1


# -- taking and restoring -------------------------------------------------------------------------


def snapshot(slam: Any, *, mode: SlamMode, map_path: str, now_s: float) -> SlamSnapshot:
    """The state of `slam` (CoreSlam, a `Checkpointable`, or anything with `occupancy_grid`)."""
    pose = slam.pose
    if isinstance(slam, CoreSlam):
        m = slam.map
        arrays: Arrays = {
            "values": m.values.copy(),
            "frame": np.array([m.origin_x_m, m.origin_y_m, m.cell_size_m]),
        }
        return SlamSnapshot(
            mode, map_path, pose, slam._last_odom, slam._last_t, "rmhc", arrays, now_s
        )
    if isinstance(slam, Checkpointable):
        odom = getattr(slam, "_last_odom", None)
        last_t = float(getattr(slam, "_last_t", pose.t))
        return SlamSnapshot(
            mode, map_path, pose, odom, last_t, "state", slam.checkpoint_state(), now_s
        )
    grid: OccupancyGrid = slam.occupancy_grid()
    arrays = {
        "cells": grid.cells.copy(),
        "frame": np.array([grid.origin_x_m, grid.origin_y_m, grid.cell_size_m]),
    }
    return SlamSnapshot(mode, map_path, pose, None, pose.t, "grid", arrays, now_s)


def restore(slam: Any, snap: SlamSnapshot) -> None:
    """Put `slam` back where `snap` left it (its mode included).

    Raises:
        ValueError: the snapshot is of another back end than `slam`.
    """
    slam.mode = snap.mode
    if snap.backend == "rmhc":
        if not isinstance(slam, CoreSlam):
            raise ValueError("an rmhc checkpoint needs the rmhc back end")
        ox, oy, cell = (float(v) for v in snap.arrays["frame"])
        values = np.ascontiguousarray(snap.arrays["values"], dtype=np.uint16)
        slam.map = CoreMap(values, ox, oy, cell)
        slam._map_empty = not bool(np.any(values != UNKNOWN))
        slam.pose = snap.pose
        slam._started = True
        slam._last_odom = snap.odom
        slam._last_t = snap.last_scan_t
        slam._poor_in_a_row = 0
        slam._ratio_average = None
        return
    if snap.backend == "state":
        if not isinstance(slam, Checkpointable):
            raise ValueError("this checkpoint needs a back end with restore_state")
        slam.restore_state(snap.arrays, snap.pose, snap.odom, snap.last_scan_t)
        return
    ox, oy, cell = (float(v) for v in snap.arrays["frame"])
    grid = OccupancyGrid(np.asarray(snap.arrays["cells"], dtype=np.int8), ox, oy, cell)
    slam.reset(mode=snap.mode, grid=grid, pose=snap.pose)


def relocate(slam: Any, pose: Pose2D) -> None:
    """Put SLAM's pose at `pose` (map frame) on the map it has: the map is kept, the next
    odometry is the new anchor and the next scans are matched from there."""
    if hasattr(slam, "relocate"):
        slam.relocate(pose)
        return
    if isinstance(slam, CoreSlam):
        slam.pose = Pose2D(pose.x, pose.y, pose.theta, slam.pose.t)
        slam._started = True
        slam._last_odom = None  # re-anchored at the next scan's odometry
        slam._poor_in_a_row = 0
        slam._ratio_average = None
        return
    slam.reset(pose=pose, grid=slam.occupancy_grid())


# -- files -----------------------------------------------------------------------------------------


def write(snap: SlamSnapshot, path: Path) -> None:
    """Write `snap` to `path` atomically (npz: the arrays and a JSON header)."""
    header = {
        "format": FORMAT,
        "mode": snap.mode,
        "map_path": snap.map_path,
        "pose": _pose_list(snap.pose),
        "odom": None if snap.odom is None else _pose_list(snap.odom),
        "last_scan_t": snap.last_scan_t if math.isfinite(snap.last_scan_t) else None,
        "backend": snap.backend,
        "saved_s": snap.saved_s,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            header_bytes = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
            named: dict[str, Any] = {f"a_{k}": v for k, v in snap.arrays.items()}
            np.savez(f, __header__=header_bytes, **named)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def read(path: Path) -> SlamSnapshot:
    """The checkpoint at `path` (ValueError when it is damaged or of another format)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(bytes(data["__header__"]).decode())
            arrays = {k[2:]: np.array(data[k]) for k in data.files if k.startswith("a_")}
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not a SLAM checkpoint ({exc})") from exc
    if header.get("format") != FORMAT:
        raise ValueError(f"{path}: checkpoint format {header.get('format')}, not {FORMAT}")
    last_t = header["last_scan_t"]
    return SlamSnapshot(
        mode=header["mode"],
        map_path=header["map_path"],
        pose=Pose2D(*header["pose"]),
        odom=None if header["odom"] is None else Pose2D(*header["odom"]),
        last_scan_t=-math.inf if last_t is None else float(last_t),
        backend=header["backend"],
        arrays=arrays,
        saved_s=float(header["saved_s"]),
    )


def _pose_list(pose: Pose2D) -> list[float]:
    return [pose.x, pose.y, pose.theta, pose.t]


class CheckpointWriter:
    """Writes snapshots on a thread of its own (the SLAM loop never waits for the disk);
    the newest one wins when the disk is slower than the period.

    Args:
        path: The checkpoint file.
        on_error: Called with the error of a failed write (the writer goes on).
    """

    def __init__(self, path: Path, on_error: Any = None) -> None:
        self.path = path
        self.on_error = on_error
        self.written = 0
        self.failed = 0
        self._pending: SlamSnapshot | None = None
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="slam-checkpoint", daemon=True)
        self._thread.start()

    def submit(self, snap: SlamSnapshot) -> None:
        with self._lock:
            self._pending = snap
        self._wake.set()

    def close(self, final: SlamSnapshot | None = None) -> None:
        """Stop the thread; write `final` (synchronously) if given."""
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=10)
        if final is not None:
            self._write(final)

    def _run(self) -> None:
        while not self._stop.is_set():
            self._wake.wait()
            self._wake.clear()
            with self._lock:
                snap, self._pending = self._pending, None
            if snap is not None:
                self._write(snap)

    def _write(self, snap: SlamSnapshot) -> None:
        try:
            write(snap, self.path)
            self.written += 1
        except Exception as exc:  # a full disk must not end SLAM
            self.failed += 1
            if self.on_error is not None:
                self.on_error(exc)
