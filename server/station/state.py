"""The ground station's one store: its current picture of the bot, typed.

Written by the intake (from the bus), the commands (the goal the server set, a trajectory
reset), the mission control (the mission shown) and the supervisor (nodes); read by the
broadcast, the REST routes and the 3D view. Values are the codec's dataclasses
(`botlab.messages`, `botlab.types`); the status board is kept as the `status` frame it is sent
as. Every access goes through `lock` (re-entrant); the getters return immutable values or
copies, so callers never hold the lock.

Listeners (`subscribe(listener)`) are called as `listener(change, detail)` after each update,
on the updating thread with `lock` held; they must be quick (build a frame, set a flag).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from botlab.alignment import TruthAlignment
from botlab.messages import MotionStatus, Path2D, PidGains, WheelTelemetry
from botlab.types import LidarScan, OccupancyGrid, Pose2D, Twist2D
from server.model.alerts import Alert, AlertBoard, AlertLevel
from server.model.trace_correction import CorrectedTrace, correct_trace
from server.station.messages import MessageLog
from server.wire.protocol import (
    POSE_SOURCES,
    NodeInfo,
    PoseSource,
    Rect,
    StatusFrame,
    TrajectoryPoint,
)


class Change(enum.StrEnum):
    """What an update changed (the listeners' first argument)."""

    POSE = "pose"  # detail: the source
    TRAJECTORY = "trajectory"  # detail: the source whose trajectory was cleared
    CORRECTED = "corrected"  # detail: the source whose trajectory was replaced, corrected
    SCAN = "scan"
    MAP = "map"
    CSPACE = "cspace"
    PATH = "path"
    GOAL = "goal"
    WHEELS = "wheels"
    PID = "pid"
    MOTION = "motion"
    STATUS = "status"
    VELOCITY = "velocity"
    NODES = "nodes"
    ALERTS = "alerts"


Listener = Callable[[Change, str | None], None]


@dataclass(frozen=True)
class MapLayerState:
    """One grid layer (the SLAM map or its C-space) with a version counter.

    Attributes:
        cells: (H, W) int8 log-odds (map) or uint8 classes (cspace); never mutated.
        origin_x_m: World x of the corner of cell (0, 0), m.
        origin_y_m: World y of the corner of cell (0, 0), m.
        cell_size_m: Side of one cell, m.
        t: Time stamp of the grid, s.
        version: Incremented on each change.
        generation: Incremented when the size, origin or cell size changes.
        changed: Bounding rectangle of the last change (None: the whole grid changed).
        tiles: The rectangles that changed, when the map came as tiles (within `changed`;
            empty: `changed` as a whole).
    """

    cells: npt.NDArray[Any]
    origin_x_m: float
    origin_y_m: float
    cell_size_m: float
    t: float
    version: int
    generation: int
    changed: Rect | None
    tiles: tuple[Rect, ...] = ()


@dataclass
class Trajectory:
    """Decimated, bounded trajectory of one pose source.

    Attributes:
        points: The kept points, oldest first (a deque with `maxlen`).
        min_step_m: A pose is kept when it moved this far from the last kept point, m ...
        min_turn_rad: ... or turned this much, rad ...
        max_gap_s: ... or this much time passed, s.
        corrections: Times the points were replaced by corrected ones (SLAM_TRAJECTORY).
        revision: Raised whenever the points are cleared or replaced (not when one is added).
    """

    points: deque[TrajectoryPoint]
    min_step_m: float
    min_turn_rad: float
    max_gap_s: float
    corrections: int = 0
    revision: int = 0

    def replace(self, rows: npt.NDArray[np.float64]) -> None:
        """Keep `rows` (N, 4: t s, x m, y m, theta rad) instead (the newest `maxlen`)."""
        self.points.clear()
        self.points.extend((t, x, y, th) for t, x, y, th in rows.tolist())
        self.corrections += 1
        self.revision += 1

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


def _same_but_time(old: Any, new: Any) -> bool:
    """Equal dataclasses but for their time stamp `t`."""
    return old is not None and dataclasses.replace(new, t=old.t) == old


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
    max_alerts: int = 50

    lock: threading.RLock = field(default_factory=threading.RLock)
    poses: dict[PoseSource, Pose2D] = field(default_factory=dict)
    trajectories: dict[PoseSource, Trajectory] = field(default_factory=dict)
    velocity: Twist2D | None = None
    scan: LidarScan | None = None
    scan_pose: Pose2D | None = None
    map: MapLayerState | None = None
    cspace: MapLayerState | None = None
    path: Path2D = field(default_factory=Path2D)
    goal: Pose2D | None = None
    wheels: deque[WheelTelemetry] = field(default_factory=deque)
    wheels_total: int = 0
    """WHEEL_TELEMETRY samples received so far (the deque keeps the last ones)."""
    pid: PidGains | None = None
    motion: MotionStatus | None = None
    status: StatusFrame = field(default_factory=StatusFrame)
    nodes: tuple[NodeInfo, ...] = ()
    truth_alignment: TruthAlignment = field(default_factory=TruthAlignment)
    """How TRUE_POSE maps into the map frame (reset with the trajectories)."""
    started_wall_s: float = field(default_factory=time.time)
    messages: MessageLog = field(default_factory=MessageLog)
    """The last decoded messages of every channel heard (the message inspector)."""
    _alerts: AlertBoard = field(default_factory=AlertBoard)
    _listeners: list[Listener] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.wheels = deque(maxlen=self.wheel_buffer_samples)
        self._alerts = AlertBoard(self.max_alerts)
        for source in POSE_SOURCES:
            self.trajectories[source] = Trajectory(
                deque(maxlen=self.trajectory_max_points),
                self.trajectory_min_step_m,
                self.trajectory_min_turn_rad,
                self.trajectory_max_gap_s,
            )

    @classmethod
    def from_settings(cls, settings: Any) -> GroundState:
        """A state sized by a `server.core.config.Settings`."""
        return cls(
            trajectory_max_points=settings.trajectory_max_points,
            trajectory_min_step_m=settings.trajectory_min_step_m,
            trajectory_min_turn_rad=settings.trajectory_min_turn_rad,
            trajectory_max_gap_s=settings.trajectory_max_gap_s,
            wheel_buffer_samples=settings.wheel_buffer_samples,
        )

    # -- listeners ---------------------------------------------------------------------------

    def subscribe(self, listener: Listener) -> None:
        """Call `listener(change, detail)` after every update (on the updating thread)."""
        with self.lock:
            self._listeners.append(listener)

    def unsubscribe(self, listener: Listener) -> None:
        with self.lock:
            if listener in self._listeners:
                self._listeners.remove(listener)

    def _notify(self, change: Change, detail: str | None = None) -> None:
        for listener in list(self._listeners):
            listener(change, detail)

    # -- updates -----------------------------------------------------------------------------

    def set_pose(self, source: PoseSource, pose: Pose2D) -> None:
        with self.lock:
            self.poses[source] = pose
            self.trajectories[source].add(pose)
            self._notify(Change.POSE, source)

    def clear_trajectories(self, *sources: PoseSource) -> None:
        """Forget the trajectories of `sources` (all when none given): their frame changed.

        Forgetting all of them (a new pose estimate) also forgets the truth alignment.
        """
        with self.lock:
            if not sources:
                self.truth_alignment.reset()
            for source in sources or POSE_SOURCES:
                self.trajectories[source].points.clear()
                self.trajectories[source].revision += 1
                self._notify(Change.TRAJECTORY, source)

    def correct_trajectory(
        self, source: PoseSource, keyframes: npt.NDArray[np.float64]
    ) -> CorrectedTrace:
        """Replace the trajectory of `source` by its correction from optimised keyframe poses
        (`server.model.trace_correction.correct_trace`; SLAM_TRAJECTORY for the SLAM trace).

        Args:
            source: Whose trajectory.
            keyframes: (M, 4) keyframe poses (t s, x m, y m, theta rad), oldest first.

        Raises:
            TraceCorrectionError: The keyframes do not fit the trajectory (it is left as it was).
        """
        with self.lock:
            trajectory = self.trajectories[source]
            trace = np.array(trajectory.points, dtype=np.float64).reshape(-1, 4)
            latest = self.poses.get(source)
            corrected = correct_trace(
                trace,
                keyframes,
                latest_t_s=None if latest is None else latest.t,
                max_points=trajectory.points.maxlen or self.trajectory_max_points,
            )
            trajectory.replace(corrected.points)
            self._notify(Change.CORRECTED, source)
            return corrected

    def set_scan(self, scan: LidarScan) -> None:
        """The latest scan, taken at the best pose known now."""
        with self.lock:
            best = self.best_pose()
            self.scan, self.scan_pose = scan, None if best is None else best[1]
            self._notify(Change.SCAN)

    def set_map(self, grid: OccupancyGrid, tiles: tuple[Rect, ...] | None = None) -> MapLayerState:
        """Store a SLAM grid; returns the new layer (its version moves only on a change).

        Args:
            grid: The map.
            tiles: The rectangles of `grid` (array cells) that changed since the last one, when
                known (SLAM_MAP_TILES); None: found by comparing the cells.
        """
        with self.lock:
            previous = self.map
            self.map = _next_layer(previous, grid.cells, grid, tiles)
            if previous is None or self.map.version != previous.version:
                self._notify(Change.MAP)
            return self.map

    def set_cspace(self, cells: npt.NDArray[np.uint8], grid: OccupancyGrid) -> MapLayerState:
        with self.lock:
            previous = self.cspace
            self.cspace = _next_layer(previous, cells, grid)
            if previous is None or self.cspace.version != previous.version:
                self._notify(Change.CSPACE)
            return self.cspace

    def set_path(self, path: Path2D) -> None:
        with self.lock:
            self.path = path
            self._notify(Change.PATH)

    def set_goal(self, goal: Pose2D | None) -> None:
        with self.lock:
            self.goal = goal
            self._notify(Change.GOAL)

    def set_velocity(self, velocity: Twist2D) -> None:
        with self.lock:
            self.velocity = velocity
            self._notify(Change.VELOCITY)

    def add_wheels(self, sample: WheelTelemetry) -> None:
        with self.lock:
            self.wheels.append(sample)
            self.wheels_total += 1
            self._notify(Change.WHEELS)

    def set_pid(self, gains: PidGains) -> None:
        """The gains the bot reports (listeners hear only of changed gains)."""
        with self.lock:
            changed = not _same_but_time(self.pid, gains)
            self.pid = gains
            if changed:
                self._notify(Change.PID)

    def set_motion(self, motion: MotionStatus) -> None:
        """The last MOTION_STATUS (listeners hear only of changes beyond its time stamp)."""
        with self.lock:
            changed = not _same_but_time(self.motion, motion)
            self.motion = motion
            if changed:
                self._notify(Change.MOTION)

    def update_status(self, **changes: Any) -> None:
        """Replace fields of the status board (`StatusFrame` field names)."""
        with self.lock:
            status = dataclasses.replace(self.status, **changes)
            if status != self.status:
                self.status = status
                self._notify(Change.STATUS)

    def set_nodes(self, nodes: list[NodeInfo]) -> None:
        """The supervisor's nodes; a node running again clears its crash alert."""
        with self.lock:
            self.nodes = tuple(nodes)
            for node in nodes:
                alert = self._alerts.get(f"node:{node.name}")
                if node.state == "running" and alert is not None and alert.active:
                    self.clear_alert(alert.key, "running again")
            self._notify(Change.NODES)

    def raise_alert(
        self,
        key: str,
        level: AlertLevel,
        source: str,
        message: str,
        *,
        detail: str = "",
        repeat: bool = True,
    ) -> None:
        """Raise (or repeat) the alert `key` (`AlertBoard.raise_alert`)."""
        with self.lock:
            _, changed = self._alerts.raise_alert(
                key, level, source, message, time.time(), detail=detail, repeat=repeat
            )
            if changed:
                self._notify(Change.ALERTS)

    def clear_alert(self, key: str, note: str | None = None) -> None:
        """Mark the alert `key` inactive, with a `note` on how it ended (no-op when it is not
        active)."""
        with self.lock:
            if self._alerts.clear(key, note):
                self._notify(Change.ALERTS)

    def acknowledge_alert(self, key: str | None = None) -> int:
        """The operator has seen alert `key` (every alert when None); how many were not yet
        acknowledged (KeyError when `key` is unknown)."""
        with self.lock:
            if key is None:
                changed = self._alerts.acknowledge_all()
            else:
                changed = int(self._alerts.acknowledge(key))
            if changed:
                self._notify(Change.ALERTS)
            return changed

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
            return list(self.path.poses)

    def current_goal(self) -> Pose2D | None:
        with self.lock:
            return self.goal

    def alerts(self) -> list[Alert]:
        with self.lock:
            return self._alerts.alerts()


def _next_layer(
    previous: MapLayerState | None,
    cells: npt.NDArray[Any],
    grid: OccupancyGrid,
    tiles: tuple[Rect, ...] | None = None,
) -> MapLayerState:
    cells = np.array(cells, copy=True)
    cells.setflags(write=False)
    frame = (grid.origin_x_m, grid.origin_y_m, grid.cell_size_m, grid.t)
    if previous is None:
        return MapLayerState(cells, *frame, version=1, generation=1, changed=None)
    same_frame = (
        previous.cells.shape == cells.shape
        and previous.cells.dtype == cells.dtype
        and (previous.origin_x_m, previous.origin_y_m, previous.cell_size_m) == frame[:3]
    )
    if not same_frame:
        generation = previous.generation + 1
        return MapLayerState(cells, *frame, previous.version + 1, generation, changed=None)
    if tiles is not None:
        tiles = _clipped(tiles, cells.shape)
    rect = changed_rect(previous.cells, cells) if tiles is None else _bounding(tiles)
    if rect is None:
        return MapLayerState(
            previous.cells, *frame, previous.version, previous.generation, Rect(0, 0, 0, 0)
        )
    version = previous.version + 1
    return MapLayerState(cells, *frame, version, previous.generation, rect, tiles or ())


def _clipped(tiles: tuple[Rect, ...], shape: tuple[int, ...]) -> tuple[Rect, ...]:
    """The parts of `tiles` on an array of `shape` (rows, cols), empty ones left out."""
    out = []
    for t in tiles:
        x0, y0 = max(t.x0, 0), max(t.y0, 0)
        x1, y1 = min(t.x0 + t.w, shape[1]), min(t.y0 + t.h, shape[0])
        if x1 > x0 and y1 > y0:
            out.append(Rect(x0, y0, x1 - x0, y1 - y0))
    return tuple(dict.fromkeys(out))


def _bounding(tiles: tuple[Rect, ...]) -> Rect | None:
    if not tiles:
        return None
    rect = tiles[0]
    for t in tiles[1:]:
        rect = rect.union(t)
    return rect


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
