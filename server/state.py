"""The ground station's current picture of the bot, kept by the bridge, read by everyone else.

`GroundState` is written from the LCM thread (through `server.bridge.Bridge`) and read by the
REST routes, the websocket senders and the 3D view. Every access goes through its `lock`
(re-entrant); the getters return immutable values or copies, so callers never hold the lock.

Listeners (`add_listener(cb)`) are called as `cb(kind)` after each update, on the LCM thread,
with `kind` one of `KINDS`; they must be quick (set a flag, put a frame).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from botlab.messages import PidGains
from botlab.types import LidarScan, OccupancyGrid, Pose2D, Twist2D
from server.frames import POSE_SOURCES, PoseSource, Rect

KINDS = (
    "pose",
    "scan",
    "map",
    "cspace",
    "path",
    "goal",
    "wheels",
    "pid",
    "motion",
    "status",
    "velocity",
)

TrajectoryPoint = tuple[float, float, float, float]
WheelSample = tuple[float, float, float, float, float, float, float]


@dataclass(frozen=True)
class MapLayerState:
    """One grid layer (the SLAM map or its C-space) with a version counter.

    Attributes:
        cells: (H, W) int8 log-odds (map) or uint8 classes (cspace); never mutated.
        version: Incremented on each change.
        changed: Bounding rectangle of the last change (None: the whole grid changed).
    """

    cells: npt.NDArray[Any]
    origin_x_m: float
    origin_y_m: float
    cell_size_m: float
    t: float
    version: int
    changed: Rect | None


@dataclass
class Trajectory:
    """Decimated, bounded trajectory of one pose source."""

    points: deque[TrajectoryPoint]
    min_step_m: float
    min_turn_rad: float
    max_gap_s: float

    def add(self, pose: Pose2D) -> bool:
        """Keep `pose` if it moved, turned or aged enough since the last kept point."""
        if self.points:
            t, x, y, th = self.points[-1]
            moved = math.hypot(pose.x - x, pose.y - y) >= self.min_step_m
            turned = abs(math.remainder(pose.theta - th, math.tau)) >= self.min_turn_rad
            aged = abs(pose.t - t) >= self.max_gap_s
            if not (moved or turned or aged):
                return False
        self.points.append((pose.t, pose.x, pose.y, pose.theta))
        return True


@dataclass
class GroundState:
    """Current state of the bot and the nodes as the server knows it.

    Build it with `GroundState.from_settings(settings)` or directly (tests).
    """

    trajectory_max_points: int = 20_000
    trajectory_min_step_m: float = 0.02
    trajectory_min_turn_rad: float = 0.05
    trajectory_max_gap_s: float = 1.0
    wheel_buffer_samples: int = 3000

    lock: threading.RLock = field(default_factory=threading.RLock)
    poses: dict[PoseSource, Pose2D] = field(default_factory=dict)
    trajectories: dict[PoseSource, Trajectory] = field(default_factory=dict)
    velocity: Twist2D | None = None
    scan: LidarScan | None = None
    scan_pose: Pose2D | None = None
    map: MapLayerState | None = None
    cspace: MapLayerState | None = None
    path: list[Pose2D] = field(default_factory=list)
    path_t: float = 0.0
    goal: Pose2D | None = None
    wheels: deque[WheelSample] = field(default_factory=deque)
    pid: PidGains | None = None
    motion: dict[str, Any] | None = None
    odometry_status: dict[str, Any] | None = None
    slam_status: dict[str, Any] | None = None
    planner_status: dict[str, Any] | None = None
    guidance_status: dict[str, Any] | None = None
    sim_status: dict[str, Any] | None = None
    exploration_status: dict[str, Any] | None = None
    started_wall_s: float = field(default_factory=time.time)
    _listeners: list[Callable[[str], None]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.wheels = deque(maxlen=self.wheel_buffer_samples)
        for source in POSE_SOURCES:
            self.trajectories[source] = Trajectory(
                deque(maxlen=self.trajectory_max_points),
                self.trajectory_min_step_m,
                self.trajectory_min_turn_rad,
                self.trajectory_max_gap_s,
            )

    @classmethod
    def from_settings(cls, settings: Any) -> GroundState:
        """A state sized by a `server.config.Settings`."""
        return cls(
            trajectory_max_points=settings.trajectory_max_points,
            trajectory_min_step_m=settings.trajectory_min_step_m,
            trajectory_min_turn_rad=settings.trajectory_min_turn_rad,
            trajectory_max_gap_s=settings.trajectory_max_gap_s,
            wheel_buffer_samples=settings.wheel_buffer_samples,
        )

    # -- listeners ---------------------------------------------------------------------------

    def add_listener(self, callback: Callable[[str], None]) -> None:
        """Call `callback(kind)` after every update (on the updating thread)."""
        with self.lock:
            self._listeners.append(callback)

    def remove_listener(self, callback: Callable[[str], None]) -> None:
        with self.lock:
            if callback in self._listeners:
                self._listeners.remove(callback)

    def notify(self, kind: str) -> None:
        """Tell the listeners `kind` changed (the caller holds `lock`)."""
        for callback in list(self._listeners):
            callback(kind)

    # -- updates (the bridge calls these with `lock` held) -------------------------------------

    def set_pose(self, source: PoseSource, pose: Pose2D) -> None:
        self.poses[source] = pose
        self.trajectories[source].add(pose)

    def set_map(self, grid: OccupancyGrid) -> MapLayerState:
        """Store a SLAM grid; returns the new layer with its changed rectangle."""
        self.map = _next_layer(self.map, grid.cells, grid)
        return self.map

    def set_cspace(self, cells: npt.NDArray[np.uint8], grid: OccupancyGrid) -> MapLayerState:
        self.cspace = _next_layer(self.cspace, cells, grid)
        return self.cspace

    def clear_trajectory(self, source: PoseSource) -> None:
        """Forget one source's trajectory (its frame changed)."""
        with self.lock:
            self.trajectories[source].points.clear()

    def clear_trajectories(self) -> None:
        with self.lock:
            for trajectory in self.trajectories.values():
                trajectory.points.clear()

    # -- reads (thread-safe) -------------------------------------------------------------------

    def best_pose(self) -> tuple[PoseSource, Pose2D] | None:
        """The SLAM pose if any, else odometry, else truth."""
        with self.lock:
            for source in ("slam", "odometry", "truth"):
                pose = self.poses.get(source)  # type: ignore[call-overload]
                if pose is not None:
                    return source, pose  # type: ignore[return-value]
            return None

    def trajectory(self, source: PoseSource) -> list[TrajectoryPoint]:
        """A copy of the kept points `(t, x, y, theta)` of one source."""
        with self.lock:
            return list(self.trajectories[source].points)

    def map_layer(self) -> MapLayerState | None:
        with self.lock:
            return self.map

    def occupancy_grid(self) -> OccupancyGrid | None:
        """The current SLAM map as a `botlab.types.OccupancyGrid`."""
        layer = self.map_layer()
        if layer is None:
            return None
        return OccupancyGrid(
            layer.cells, layer.origin_x_m, layer.origin_y_m, layer.cell_size_m, layer.t
        )

    def latest_scan(self) -> tuple[LidarScan, Pose2D | None] | None:
        with self.lock:
            return None if self.scan is None else (self.scan, self.scan_pose)

    def current_path(self) -> list[Pose2D]:
        with self.lock:
            return list(self.path)

    def current_goal(self) -> Pose2D | None:
        with self.lock:
            return self.goal


def _next_layer(
    previous: MapLayerState | None, cells: npt.NDArray[Any], grid: OccupancyGrid
) -> MapLayerState:
    cells = np.array(cells, copy=True)
    cells.setflags(write=False)
    same_frame = (
        previous is not None
        and previous.cells.shape == cells.shape
        and previous.cells.dtype == cells.dtype
        and previous.origin_x_m == grid.origin_x_m
        and previous.origin_y_m == grid.origin_y_m
        and previous.cell_size_m == grid.cell_size_m
    )
    if previous is None or not same_frame:
        version = 1 if previous is None else previous.version + 1
        return MapLayerState(
            cells, grid.origin_x_m, grid.origin_y_m, grid.cell_size_m, grid.t, version, None
        )
    rect = changed_rect(previous.cells, cells)
    if rect is None:
        return MapLayerState(
            previous.cells,
            grid.origin_x_m,
            grid.origin_y_m,
            grid.cell_size_m,
            grid.t,
            previous.version,
            Rect(0, 0, 0, 0),
        )
    return MapLayerState(
        cells,
        grid.origin_x_m,
        grid.origin_y_m,
        grid.cell_size_m,
        grid.t,
        previous.version + 1,
        rect,
    )


def changed_rect(old: npt.NDArray[Any], new: npt.NDArray[Any]) -> Rect | None:
    """Bounding rectangle of the cells that differ (None when none do); same shapes."""
    diff = old != new
    rows = np.flatnonzero(diff.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(diff.any(axis=0))
    y0, y1 = int(rows[0]), int(rows[-1])
    x0, x1 = int(cols[0]), int(cols[-1])
    return Rect(x0, y0, x1 - x0 + 1, y1 - y0 + 1)
