"""Bus -> typed state: every channel the ground station shows, decoded with its codec.

Each channel is subscribed with the codec of its type in the channel table
(`botlab.codec.channel_codec`), and every status channel of the table (`Channel.status`) goes
on the status board with no list here. Handlers run on the bus's thread and get the codec's
dataclasses. Poses are checked to be
finite (TRUE_POSE aligned to the map frame first), grids start the C-space overlay on a worker
thread, statuses go on the state's status board and, for the planner, guidance, explorer, the
odometry poses and the sim's collisions, to the mission control too; MBOT_ANALOG_IN's battery
voltage becomes the status board's battery readout (`server.model.battery`); the monitor hears
what may raise an alert (diagnostics, collisions, wheel stalls, the planner's answers, pose
arrivals, the battery's level).
SLAM_TRAJECTORY (the optimised keyframe poses after a loop closure) replaces the SLAM trace by
its correction (`server.model.trace_correction`); one that does not fit it is refused.
Malformed bytes and failing handlers are dropped and counted by `Bus` (`bus.stats`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from botlab import channels as ch
from botlab.bus import Bus
from botlab.channels import status_channels
from botlab.clock import WALL, Clock
from botlab.codec import channel_codec
from botlab.maptiles import MapFeed, MosaicUpdate
from botlab.messages import (
    AnalogReading,
    ExplorationProgress,
    ExplorationStatus,
    GuidanceStatus,
    MapTiles,
    Path2D,
    PlannerRequest,
    PlannerStatus,
    WheelTelemetry,
)
from botlab.types import OccupancyGrid, Pose2D
from server.model.alerts import AlertLevel
from server.model.battery import BatteryConfig, battery_readout, worth_showing
from server.station.monitor import Monitor
from server.station.overlay import CSpaceParams, CSpaceWorker
from server.station.state import GroundState
from server.wire.protocol import POSE_CHANNELS, PoseSource, Rect

log = logging.getLogger(__name__)

COUNTED_ONLY = (ch.MBOT_ENCODERS, ch.MBOT_IMU, ch.MBOT_TIMESYNC)
"""Decoded (a malformed one counts as dropped) and shown in the rates only: raw encoder ticks
are never interpreted, and MBOT_TIMESYNC is only listened to (publishing it would reset the
bot's clock)."""
SAME_GOAL_M = 1e-4
"""A PATH_REQUEST this close to the goal shown is the same goal (ours come back as float32)."""


class MissionFollower(Protocol):
    """What the intake tells the missions (`server.control.mission_control.MissionControl`)."""

    def on_planner(self, status: PlannerStatus) -> None: ...
    def on_guidance(self, status: GuidanceStatus) -> None: ...
    def on_exploration(self, status: ExplorationStatus) -> None: ...
    def on_exploration_progress(self, progress: ExplorationProgress) -> None: ...
    def on_pose(self, pose: Pose2D) -> None: ...
    def on_map(self, grid: OccupancyGrid) -> None: ...
    def on_collisions(self, total: int) -> None: ...


def _check_finite(pose: Pose2D, what: str) -> Pose2D:
    if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta)):
        raise ValueError(f"non-finite pose on {what}")
    return pose


class Intake:
    """Subscribes the bus and keeps the state.

    Args:
        bus: The bot's bus (started and stopped by the app).
        state: Where everything is stored.
        missions: Told of the statuses and poses missions follow.
        monitor: Told of what may raise an alert.
        cspace: The C-space overlay's parameters.
        battery: The battery's figures (charge estimate, alert thresholds).
        clock: The station's monotonic clock (whether SLAM_MAP_TILES still come): the wall's,
            or the sim's under `--sim-time`.
    """

    def __init__(
        self,
        bus: Bus,
        state: GroundState,
        missions: MissionFollower,
        monitor: Monitor,
        cspace: CSpaceParams,
        battery: BatteryConfig | None = None,
        *,
        clock: Clock = WALL,
    ) -> None:
        self.bus, self.state, self.missions, self.monitor = bus, state, missions, monitor
        self.clock = clock
        self.battery = battery or BatteryConfig()
        self.cspace_params = cspace
        self.cspace_worker = CSpaceWorker(cspace, state.set_cspace, self._cspace_failed)
        # SLAM's growing map from SLAM_MAP_TILES (and the whole SLAM_MAP while tiles come)
        self.map_feed = MapFeed()
        self._showing_mosaic = False  # the map shown is the mosaic's (else a SLAM_MAP as it came)

    def start(self) -> None:
        """Subscribe every channel and start the C-space worker (the bus thread is the app's)."""
        for channel, handler in self.handlers().items():
            self.bus.subscribe(channel, channel_codec(channel), self._logged(channel, handler))
        self.cspace_worker.start()

    def handlers(self) -> dict[str, Callable[[Any], None]]:
        """The handler of each channel the intake hears."""
        handlers: dict[str, Callable[[Any], None]] = {
            channel: self._pose_handler(channel, source)
            for channel, source in POSE_CHANNELS.items()
        }
        handlers |= {
            ch.LIDAR: self.state.set_scan,
            ch.SLAM_MAP: self._on_map,
            ch.SLAM_MAP_TILES: self._on_tiles,
            ch.SLAM_TRAJECTORY: self._on_slam_trajectory,
            ch.CONTROLLER_PATH: self.state.set_path,
            ch.PATH_REQUEST: self._on_path_request,
            ch.MBOT_VEL: self.state.set_velocity,
            ch.WHEEL_TELEMETRY: self._on_wheels,
            ch.MBOT_MOTOR_PWM: self.monitor.on_motor_pwm,
            ch.MBOT_MOTOR_VEL: self.monitor.on_motor_velocities,
            ch.PID_GAINS: self.state.set_pid,
            ch.MOTION_STATUS: self.state.set_motion,
            ch.DIAGNOSTICS: self.monitor.on_diagnostic,
            ch.MBOT_ANALOG_IN: self._on_analog,
        }
        m, watch = self.missions, self.monitor
        followers: dict[str, tuple[Callable[[Any], object], ...]] = {
            ch.PLANNER_STATUS: (m.on_planner, watch.on_planner),
            ch.GUIDANCE_STATUS: (m.on_guidance, watch.on_guidance),
            ch.EXPLORATION_STATUS: (m.on_exploration,),
            ch.EXPLORATION_PROGRESS: (m.on_exploration_progress,),
            ch.SIM_STATUS: (lambda status: m.on_collisions(status.collisions), watch.on_sim),
        }
        for status in status_channels():
            followed = followers.get(status.name, ())
            handlers[status.name] = self._status_handler(status.status, followed)
        handlers |= dict.fromkeys(COUNTED_ONLY, _ignore)
        return handlers

    def _logged(self, channel: str, handler: Callable[[Any], None]) -> Callable[[Any], None]:
        """`handler`, the message kept for the inspector first (`GroundState.messages`)."""
        log = self.state.messages

        def handle(message: Any) -> None:
            log.record(channel, message)
            handler(message)

        return handle

    def stop(self) -> None:
        self.cspace_worker.stop()

    def _cspace_failed(self, message: str) -> None:
        self.state.raise_alert("server:cspace", AlertLevel.ERROR, "server", message)

    def _pose_handler(self, channel: str, source: PoseSource) -> Callable[[Pose2D], None]:
        def handle(pose: Pose2D) -> None:
            _check_finite(pose, channel)
            state = self.state
            with state.lock:
                if source == "truth":
                    pose = state.truth_alignment.on_truth(pose)
                elif state.truth_alignment.on_reference(pose, source):
                    state.clear_trajectories("truth")
                state.set_pose(source, pose)
            self.monitor.on_pose(source)
            if source == "odometry":
                self.missions.on_pose(pose)

        return handle

    def _on_slam_trajectory(self, path: Path2D) -> None:
        """SLAM's optimised keyframe poses (after a loop closure): the SLAM trace is redrawn
        from them. One that does not fit the trace (`TraceCorrectionError`) is dropped and
        counted."""
        keyframes = np.array([(p.t, p.x, p.y, p.theta) for p in path.poses], dtype=np.float64)
        corrected = self.state.correct_trajectory("slam", keyframes.reshape(-1, 4))
        log.debug(
            "SLAM trace corrected from %d keyframes (points moved up to %.3f m)",
            corrected.keyframes,
            corrected.moved_m,
        )

    def _on_tiles(self, tiles: MapTiles) -> None:
        """Changed tiles: the map shown is the mosaic (its array grows in chunks, so the
        dashboard gets the changed tiles, not the whole map, on most messages)."""
        self._show_mosaic(self.map_feed.on_tiles(tiles, self.clock.now_s()))

    def _on_map(self, grid: OccupancyGrid) -> None:
        """A whole map: while tiles come it only fills in tiles not received yet; alone (an
        MBot's SLAM), it is the map as it came."""
        feed, now_s = self.map_feed, self.clock.now_s()
        if feed.tiles_live(now_s):
            self._show_mosaic(feed.on_grid(grid, now_s))
            return
        feed.remember(grid)
        self._showing_mosaic = False
        self._show(grid)

    def _show_mosaic(self, update: MosaicUpdate) -> None:
        if not update.changed:
            return
        m = self.map_feed.mosaic
        tiles = None
        if self._showing_mosaic and not (update.reframed or update.grown):
            tiles = tuple(Rect(r.x0 - m.col0, r.y0 - m.row0, r.w, r.h) for r in update.rects)
        self._showing_mosaic = True
        self._show(m.grid(), tiles)

    def _show(self, grid: OccupancyGrid, tiles: tuple[Rect, ...] | None = None) -> None:
        with self.state.lock:
            previous = self.state.map
            layer = self.state.set_map(grid, tiles)
        if previous is None or layer.version != previous.version:
            self.cspace_worker.submit(grid)
            self.missions.on_map(grid)

    def _on_wheels(self, sample: WheelTelemetry) -> None:
        self.state.add_wheels(sample)
        self.monitor.on_wheels(sample)

    def _on_analog(self, reading: AnalogReading) -> None:
        """MBOT_ANALOG_IN: the battery readout on the status board (once a `show_period_s`, at
        once on a new level; a non-finite voltage is dropped and counted), and the monitor told
        of its level."""
        volts = reading.battery_v
        if not math.isfinite(volts):
            raise ValueError(f"non-finite battery voltage on MBOT_ANALOG_IN: {volts}")
        with self.state.lock:
            previous = self.state.status.battery
            readout = battery_readout(
                volts, reading.t, None if previous is None else previous.level, self.battery
            )
            if worth_showing(readout, previous, self.battery):
                self.state.update_status(battery=readout)
        self.monitor.on_battery(readout, self.battery)

    def _on_path_request(self, request: PlannerRequest) -> None:
        """A goal sent by anyone (this server, the explorer, another ground station); a
        non-finite goal cancels the planner's goal: none is shown."""
        if not (math.isfinite(request.goal.x) and math.isfinite(request.goal.y)):
            with self.state.lock:
                if self.state.goal is not None:
                    self.state.set_goal(None)
            return
        goal = request.goal
        with self.state.lock:
            old = self.state.goal
            same = old is not None and all(
                abs(a - b) < SAME_GOAL_M
                for a, b in ((old.x, goal.x), (old.y, goal.y), (old.theta, goal.theta))
            )
            if not same:
                self.state.set_goal(goal)

    def _status_handler(
        self, board_field: str, followers: tuple[Callable[[Any], object], ...]
    ) -> Callable[[Any], None]:
        """Put a status on the board (`StatusFrame.<board_field>`), then tell each follower."""

        def handle(status: Any) -> None:
            self.state.update_status(**{board_field: status})
            for follow in followers:
                follow(status)

        return handle


def _ignore(_message: object) -> None:
    """The handler of channels that are only counted."""
