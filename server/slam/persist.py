"""SLAM state that survives the SLAM process: checkpoints, resuming them, relocating the pose.

A checkpoint (`SlamSnapshot`) holds the mode, the map file a localization run uses, the pose
at the last processed scan, the odometry at that scan (the anchor: a resumed SLAM predicts
from it with the odometry that arrives after the restart, so a robot that kept driving while
SLAM was down is found where odometry carried it, then matched on the kept map), and the
back end's own arrays. `write` is atomic (a temporary file in the same folder, fsync, rename,
fsync of the folder): a kill -9 at any moment leaves the previous checkpoint or the new one,
never a torn file.

Back ends: `GraphSlam` is saved as its keyframes (front-end and optimised poses, the scan
rays each one renders, path lengths) and its front-end state; resumed, the graph is rebuilt as
a chain of the optimised relative poses (so the map renders exactly as it did, loop closures
included, and later loops still close onto it) and the front end's submap from the last
keyframes. `CoreSlam` (the seed's grid SLAM) is saved as its uint16 map, exactly. A back end
offering `checkpoint_state()` / `restore_state(...)` is saved as it says; any other falls back
to its occupancy grid, reloaded with `reset(grid=...)`.

`relocate` puts the pose somewhere on the current map without clearing it (*Set pose*).
Pure: no files except `write` / `read`, no clock (times are passed in).
"""

from __future__ import annotations

import json
import math
import threading
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from botlab.atomic import write_atomically
from botlab.maptiles import MAX_CELLS, POSE_LIMIT_M, pose_within_limit
from botlab.types import OccupancyGrid, Pose2D
from server.slam.config import SlamMode
from server.slam.graphslam import GraphSlam, Keyframe, Submap
from server.slam.grid import UNKNOWN, CoreMap
from server.slam.slam import CoreSlam
from server.slam.tiles import TiledMap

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
        if "known" in self.arrays:
            return int(self.arrays["known"][0])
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
    if isinstance(slam, GraphSlam):
        return SlamSnapshot(
            mode, map_path, pose, slam._last_odom, slam._last_t, "graph", graph_arrays(slam), now_s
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
    if snap.backend == "graph":
        if not isinstance(slam, GraphSlam):
            raise ValueError("a graph checkpoint needs the graph back end")
        restore_graph(slam, snap)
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
    if isinstance(slam, GraphSlam):
        if slam._anchor is not None:  # the local pose whose global pose is `pose`
            kf = slam._anchor
            local = slam._anchor_local.compose(kf.pose.inverse().compose(pose))
        else:
            local = pose
        slam._local = Pose2D(local.x, local.y, local.theta, slam._local.t)
        slam.pose = Pose2D(pose.x, pose.y, pose.theta, slam.pose.t)
        slam._started = True
        slam._last_odom = None
        slam._poor_in_a_row = 0
        return
    if isinstance(slam, CoreSlam):
        slam.pose = Pose2D(pose.x, pose.y, pose.theta, slam.pose.t)
        slam._started = True
        slam._last_odom = None  # re-anchored at the next scan's odometry
        slam._poor_in_a_row = 0
        slam._ratio_average = None
        return
    slam.reset(pose=pose, grid=slam.occupancy_grid())


# -- checking a checkpoint before it is resumed ----------------------------------------------------


def check(snap: SlamSnapshot) -> None:
    """Refuse (ValueError) a checkpoint SLAM could not go on from: a pose, anchor or keyframe
    that is not finite or lies beyond `POSE_LIMIT_M` (the map would grow out to it: a pose at
    x = 1e4 m made every resumed SLAM ask for 321 GiB), arrays of the wrong shape or lengths
    that do not add up, a map larger than `MAX_CELLS`."""
    poses = [("pose", snap.pose)] + ([] if snap.odom is None else [("odometry", snap.odom)])
    for name, pose in poses:
        if not (math.isfinite(pose.theta) and pose_within_limit(pose.x, pose.y)):
            raise ValueError(
                f"checkpoint {name} ({pose.x:.6g}, {pose.y:.6g}, {pose.theta:.6g}) is not finite "
                f"or beyond {POSE_LIMIT_M:g} m"
            )
    a = snap.arrays
    try:
        if snap.backend == "graph":
            _check_graph(a)
        elif snap.backend in ("rmhc", "grid"):
            cells = a["values"] if snap.backend == "rmhc" else a["cells"]
            frame = np.asarray(a["frame"], dtype=np.float64)
            if cells.ndim != 2 or cells.size > MAX_CELLS:
                raise ValueError(f"a map of shape {cells.shape}")
            if frame.shape != (3,) or not np.all(np.isfinite(frame)) or frame[2] <= 0:
                raise ValueError(f"map frame {frame.tolist()}")
    except KeyError as exc:
        raise ValueError(f"checkpoint lacks {exc}") from None


def _check_graph(a: Arrays) -> None:
    n = len(a["kf_pose"])
    for key in ("kf_local", "kf_pose", "local"):
        rows = np.asarray(a[key], dtype=np.float64)
        if rows.ndim != 2 or rows.shape[1] != 4 or not np.all(np.isfinite(rows[:, :3])):
            raise ValueError(f"{key}: not rows of finite poses")
        if np.any(np.abs(rows[:, :2]) > POSE_LIMIT_M):
            raise ValueError(f"{key}: a pose beyond {POSE_LIMIT_M:g} m")
    if "anchor" in a:  # absent from checkpoints written before keyframe merging
        anchor = np.asarray(a["anchor"], dtype=np.float64)
        if (
            anchor.ndim != 2
            or anchor.shape[1] != 5
            or anchor.shape[0] > 1
            or not np.all(np.isfinite(anchor[:, :4]))
            or np.any(np.abs(anchor[:, 1:3]) > POSE_LIMIT_M)
            or (anchor.shape[0] == 1 and not 0 <= anchor[0, 0] < n)
        ):
            raise ValueError("anchor: not one finite keyframe and pose")
    offsets = np.asarray(a["ray_offsets"])
    if (
        len(a["kf_local"]) != n
        or len(a["kf_path"]) != n
        or len(a["local"]) != 1
        or offsets.shape != (n + 1,)
        or offsets[0] != 0
        or np.any(np.diff(offsets) < 0)
    ):
        raise ValueError("keyframe arrays of different lengths")
    for key in ("ray_ox", "ray_oy", "ray_ex", "ray_ey", "ray_hit"):
        if a[key].shape != (int(offsets[-1]),):
            raise ValueError(f"{key}: {a[key].shape[0]} rays, not {int(offsets[-1])}")
    for key in ("ray_ox", "ray_oy", "ray_ex", "ray_ey"):
        if not np.all(np.isfinite(a[key])):
            raise ValueError(f"{key}: not finite")


# -- the graph back end ---------------------------------------------------------------------------


def _pose_rows(poses: list[Pose2D]) -> npt.NDArray[np.float64]:
    return np.array([[p.x, p.y, p.theta, p.t] for p in poses], dtype=np.float64).reshape(-1, 4)


def graph_arrays(slam: GraphSlam) -> Arrays:
    """GraphSlam's keyframes and front-end state as arrays (see the module docstring)."""
    kfs = slam.keyframes
    rays = [kf.rays for kf in kfs]
    sizes = [len(r[0]) for r in rays]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)

    def column(i: int, dtype: Any) -> npt.NDArray[Any]:
        parts = [np.asarray(r[i], dtype=dtype) for r in rays]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype)

    odom = slam._last_odom
    grid = slam.occupancy_grid()
    return {
        "kf_local": _pose_rows([kf.local for kf in kfs]),
        "kf_pose": _pose_rows([kf.pose for kf in kfs]),
        "kf_path": np.array([kf.path_m for kf in kfs], dtype=np.float64),
        "ray_offsets": offsets,
        "ray_ox": column(0, np.float32),
        "ray_oy": column(1, np.float32),
        "ray_ex": column(2, np.float32),
        "ray_ey": column(3, np.float32),
        "ray_hit": column(4, np.bool_),
        "local": _pose_rows([slam._local]),
        "odom": _pose_rows([odom]) if odom is not None else np.zeros((0, 4)),
        "path": np.array([slam._path_m, slam._last_closure_path_m], dtype=np.float64),
        # The keyframe the front end follows (an old one after a merge) and its local pose.
        "anchor": (
            np.zeros((0, 5))
            if slam._anchor is None
            else np.array([[slam._anchor.node, *_pose_rows([slam._anchor_local])[0]]])
        ),
        "known": np.array([int(np.count_nonzero(grid.cells))], dtype=np.int64),
    }


def restore_graph(slam: GraphSlam, snap: SlamSnapshot) -> None:
    """Rebuild GraphSlam from `graph_arrays`: keyframes, a graph chained on their optimised
    relative poses, the map (rendered from them) and a front-end submap of the last ones."""
    a = snap.arrays
    slam._start()
    slam.mode = snap.mode
    offsets = a["ray_offsets"]
    for node, (local, pose, path_m) in enumerate(
        zip(a["kf_local"], a["kf_pose"], a["kf_path"], strict=True)
    ):
        lo, hi = int(offsets[node]), int(offsets[node + 1])
        rays = tuple(a[k][lo:hi].copy() for k in ("ray_ox", "ray_oy", "ray_ex", "ray_ey"))
        is_hit = a["ray_hit"][lo:hi].copy()
        ex, ey = rays[2].astype(np.float64), rays[3].astype(np.float64)
        kf = Keyframe(
            node,
            Pose2D(*local),
            Pose2D(*pose),
            float(path_m),
            (rays[0], rays[1], rays[2], rays[3], is_hit),
            (np.ascontiguousarray(ex[is_hit]), np.ascontiguousarray(ey[is_hit])),
        )
        slam.graph.add_node(node, kf.pose)
        if slam.keyframes:
            last = slam.keyframes[-1]
            relative = kf.pose.relative_to(last.pose)
            sigmas = slam._odom_sigmas(last, kf)
            slam.graph.add_constraint(last.node, node, relative, sigmas)
            slam._add_edge(last.node, node, relative, sigmas)
        slam.keyframes.append(kf)
    if slam.keyframes:
        estimates = slam.graph.optimize()
        for kf in slam.keyframes:
            kf.pose = estimates.get(kf.node, kf.pose)
    slam._xy = np.array([[kf.pose.x, kf.pose.y] for kf in slam.keyframes]).reshape(-1, 2)
    slam._path = a["kf_path"].astype(np.float64).copy()
    slam._local_xyt = np.asarray(a["kf_local"], np.float64)[:, :3].reshape(-1, 3).copy()
    slam._map_dirty = True
    slam._rendered_nodes = 0
    _rebuild_submap(slam)
    local = Pose2D(*a["local"][0])
    slam._local = local
    if slam.keyframes:
        slam._anchor, slam._anchor_local = slam.keyframes[-1], slam.keyframes[-1].local
        anchor = np.asarray(a.get("anchor", np.zeros((0, 5))), np.float64).reshape(-1, 5)
        if anchor.shape[0] == 1 and 0 <= int(anchor[0, 0]) < len(slam.keyframes):
            slam._anchor = slam.keyframes[int(anchor[0, 0])]
            slam._anchor_local = Pose2D(*(float(v) for v in anchor[0, 1:]))
    slam.pose = snap.pose
    slam._started = True
    slam._last_odom = snap.odom
    slam._last_t = snap.last_scan_t
    slam._last_inserted = local
    slam._path_m, slam._last_closure_path_m = (float(v) for v in a["path"])
    slam.stats.keyframes = len(slam.keyframes)


def _rebuild_submap(slam: GraphSlam) -> None:
    """The front end's submap (local frame) from the last keyframes' rays."""
    recent = slam.keyframes[-max(1, slam.config.graph.submap_scans) :]
    if not recent:
        return
    submap = Submap(TiledMap(slam.config.cell_size_m))
    c = slam.config
    for kf in recent:
        ox, oy, ex, ey, is_hit = kf.rays
        wox, woy = _to_frame(kf.local, ox, oy)
        wex, wey = _to_frame(kf.local, ex, ey)
        submap.map.insert_rays(
            wox,
            woy,
            wex,
            wey,
            is_hit,
            hole_width_m=c.hole_width_mm / 1000.0,
            quality=c.map_quality,
            free_quality=int(c.map_quality * c.no_return_quality_factor),
        )
        submap.scans += 1
    slam.submaps = [submap]


def _to_frame(
    pose: Pose2D, x: npt.NDArray[Any], y: npt.NDArray[Any]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Points (m) in the frame of `pose` into the frame `pose` is given in."""
    cos, sin = math.cos(pose.theta), math.sin(pose.theta)
    x64, y64 = x.astype(np.float64), y.astype(np.float64)
    return pose.x + cos * x64 - sin * y64, pose.y + sin * x64 + cos * y64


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
    header_bytes = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    named: dict[str, Any] = {f"a_{k}": v for k, v in snap.arrays.items()}
    write_atomically(path, lambda f: np.savez(f, __header__=header_bytes, **named))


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
