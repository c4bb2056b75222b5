"""The dashboard's replay: a recording played into a replay state beside the live one.

Opening a recording (`POST /api/replay`) builds a `ReplayStage`: its own `GroundState`, fed
through its own `Intake` on a private in-process bus (`memq://`, which reaches no network), and
its own `Broadcast`; `server.feed.views` shows it to every client instead of the live state. The
live bus, the live state, the nodes (live SLAM and its checkpoints) and the missions are not
touched; the live broadcast goes on sending the server's own facts (nodes, alerts).

Seeking builds a fresh stage holding the recorded state at that moment, with no history of
the stage before: the latest message of every channel at or before t (so the map is the last
SLAM_MAP recorded by then: seeking backwards restores that moment's map, not a smear), the
wheel samples of the last 12 s (the PID plots), and the trajectories, poses and truth
alignment the live server would have had (`server.recording.replay_index.PoseHistory`, one pass at
open). Playing feeds the stage from there with the recorded timing
(`botlab.recording.player.Player`, never a command channel).

While a recording is open, control of the robot is off (`server.control.gate`): what is shown is not
the robot's present. Opening is refused while a mission runs, and while the recording is
still being written.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from botlab import channels as ch
from botlab.bus import Bus, ChannelStats
from botlab.messages import (
    ExplorationProgress,
    ExplorationStatus,
    GuidanceStatus,
    PlannerStatus,
    WheelTelemetry,
)
from botlab.recording.eventlog import EventHeader
from botlab.recording.pacing import ReplayConfig, is_command_channel
from botlab.recording.player import Player
from botlab.recording.timeline import TimedMessage, Timeline
from botlab.types import OccupancyGrid, Pose2D
from lcmtypes import wheel_telemetry_t
from server.control.gate import ControlGate
from server.core.config import Settings
from server.core.errors import ServiceError
from server.feed.broadcast import Broadcast
from server.feed.hub import Hub
from server.feed.views import Views
from server.recording.replay_events import ReplayEvents, find_events
from server.recording.replay_index import Decimation, PoseHistory
from server.station.intake import Intake
from server.station.monitor import Monitor
from server.station.overlay import CSpaceParams
from server.station.state import GroundState
from server.wire.protocol import POSE_CHANNELS, ReplayFrame, encode

log = logging.getLogger(__name__)

MIN_SPEED, MAX_SPEED = 0.25, 8.0
"""Replay speeds the dashboard offers, log seconds per second."""
TICK_PERIOD_S = 0.2
"""The `replay` frame's period while playing, s."""
MEMQ_URL = "memq://"
FALLBACK_MESSAGES = 8
"""A seek shows the latest message of a channel the intake takes among this many."""
_WHEELS_RECORD = np.dtype([("fingerprint", "S8"), ("utime", ">i8"), ("values", ">f4", (8,))])
"""wheel_telemetry_t on the wire: setpoints, measured speeds, duties, integrators (2 each)."""
FIRST_AFTER_CHANNELS = (ch.SLAM_MAP,)
"""Channels a seek before their first message shows that first message of (the map: a
recording opened at 0 shows its first map, not an empty panel)."""
WHEELS_WINDOW_S = 12.0
"""Wheel samples a seek puts in the state: this long before t (the PID plots show 10 s), at
most `wheel_buffer_samples`."""


class ReplayError(ServiceError):
    """A replay request that cannot be carried out; `status` is the HTTP answer."""


class _NoMissions:
    """The replay stage's intake tells no missions: a recording is only shown."""

    def on_planner(self, status: PlannerStatus) -> None:
        pass

    def on_guidance(self, status: GuidanceStatus) -> None:
        pass

    def on_exploration(self, status: ExplorationStatus) -> None:
        pass

    def on_exploration_progress(self, progress: ExplorationProgress) -> None:
        pass

    def on_pose(self, pose: Pose2D) -> None:
        pass

    def on_map(self, grid: OccupancyGrid) -> None:
        pass

    def on_collisions(self, total: int) -> None:
        pass


class ReplayStage:
    """One replay state: a `GroundState` fed through an `Intake` on a private `memq://` bus.

    Args:
        settings: Sizes of the state, the C-space overlay, the frame rates.
        hub: The clients (its broadcast sends there once shown).
    """

    def __init__(self, settings: Settings, hub: Hub) -> None:
        self.bus = Bus(MEMQ_URL)
        self.state = GroundState.from_settings(settings)
        self.state.update_status(replay=True)
        self.intake = Intake(
            self.bus,
            self.state,
            _NoMissions(),
            Monitor(self.state, self.bus.stats),
            CSpaceParams.from_settings(settings),
        )
        self.broadcast = Broadcast(self.state, hub, settings, self.bus.stats, server_facts=False)
        self.dropped_commands = 0
        self.ticker: concurrent.futures.Future[None] | None = None
        self.intake.start()

    def feed(self, channel: str, data: bytes) -> None:
        """One recorded message into the state (command channels are dropped and counted)."""
        if is_command_channel(channel):
            self.dropped_commands += 1
            return
        self.bus.publish_bytes(channel, data)
        self.bus.handle_pending()

    def forget_arrivals(self) -> None:
        """Rates start from here (messages fed to build the stage are not traffic)."""
        for stats in self.bus.stats.values():
            stats.arrivals.clear()

    def close(self) -> None:
        if self.ticker is not None:
            self.ticker.cancel()
        self.broadcast.stop()
        self.intake.stop()


@dataclass
class _Session:
    """An open recording."""

    name: str
    path: Path
    timeline: Timeline
    poses: PoseHistory
    stage: ReplayStage
    position_us: int
    events: ReplayEvents
    speed: float = 1.0
    player: Player | None = None
    thread: threading.Thread | None = None


class ReplayService:
    """Opens, plays, pauses, seeks and closes the dashboard's replay.

    Args:
        settings: The app's settings.
        views: Shows the replay stage to the clients.
        gate: Closed while a recording is open.
        live: The live state (its status board says `replay`).
        mission_active: True while a mission runs (opening is refused then).
        recordings: The recordings folder's `path_of(name)` and the name being recorded.
    """

    def __init__(
        self,
        settings: Settings,
        views: Views,
        gate: ControlGate,
        live: GroundState,
        *,
        mission_active: Callable[[], bool],
        path_of: Callable[[str], Path],
        recording_name: Callable[[], str | None],
    ) -> None:
        self.settings, self.views, self.gate, self.live = settings, views, gate, live
        self.mission_active = mission_active
        self.path_of, self.recording_name = path_of, recording_name
        self.decimation = Decimation(
            settings.trajectory_min_step_m,
            settings.trajectory_min_turn_rad,
            settings.trajectory_max_gap_s,
            settings.trajectory_max_points,
        )
        self.loop: asyncio.AbstractEventLoop | None = None
        self._lock = threading.RLock()
        self._session: _Session | None = None

    # -- requests -----------------------------------------------------------------------------

    def open(self, name: str, t_s: float = 0.0) -> ReplayFrame:
        """Open `name` at `t_s` (paused); another open recording is closed first.

        Raises:
            ReplayError: 409 while a mission runs or the recording is being written, 422 for a
                recording with no messages or a time outside it.
        """
        path = self.path_of(name)
        if name == self.recording_name():
            raise ReplayError(409, f"{name} is being recorded: stop recording to replay it")
        if self.mission_active():
            raise ReplayError(409, "a mission is running: cancel it (or STOP) before replaying")
        with self._lock:
            self.close()
            timeline = Timeline(path)
            try:
                if not timeline.headers:
                    raise ReplayError(422, f"{name} holds no messages")
                _check_time(t_s, timeline.duration_s)
                poses = PoseHistory(timeline.trajectory_arrays(), self.decimation)
                stage = self._stage_at(timeline, poses, t_s)
                events = find_events(timeline)
            except BaseException:
                timeline.close()
                raise
            position = timeline.timestamp_us(t_s)
            self._session = _Session(name, path, timeline, poses, stage, position, events)
            reason = f"replaying {name}: close the replay to control the robot"
            self.gate.close(reason)
            self.live.update_status(replay=True)
            self._show(stage)
            log.info("replay of %s open (%.1f s)", name, timeline.duration_s)
            return self._publish()

    def close(self) -> ReplayFrame:
        """Back to the live view; control is on again (nothing open: no change)."""
        with self._lock:
            session = self._session
            if session is not None:
                self._stop_player(session)
                self.gate.open()
                self.live.update_status(replay=False)
                self.views.show(None)
                session.stage.close()
                session.timeline.close()
                self._session = None
                log.info("replay of %s closed", session.name)
            return self._publish()

    def update(
        self, *, playing: bool | None = None, t_s: float | None = None, speed: float | None = None
    ) -> ReplayFrame:
        """Seek (`t_s`), change the speed, play or pause; in that order.

        Raises:
            ReplayError: 409 when nothing is open, 422 for a time or speed out of range.
        """
        if speed is not None and not MIN_SPEED <= speed <= MAX_SPEED:
            raise ReplayError(422, f"speed must be {MIN_SPEED} to {MAX_SPEED}")
        with self._lock:
            session = self._require()
            was_playing = session.thread is not None
            self._stop_player(session)
            if t_s is not None:
                _check_time(t_s, session.timeline.duration_s)
                self._seek(session, t_s)
            if speed is not None:
                session.speed = speed
            if playing if playing is not None else was_playing:
                self._start_player(session)
            return self._publish()

    def frame(self) -> ReplayFrame:
        """The `replay` frame now."""
        with self._lock:
            session = self._session
            if session is None:
                return ReplayFrame()
            timeline = session.timeline
            position = self._position_us(session)
            first_map = timeline.first_us(ch.SLAM_MAP)
            has_map = first_map is not None
            message = None
            if not has_map:
                message = (
                    f"{session.name} holds no SLAM_MAP: no map is shown; run SLAM on it to "
                    "make a recording with maps"
                )
            return ReplayFrame(
                open=True,
                name=session.name,
                duration_s=round(timeline.duration_s, 6),
                t_s=round(max(0.0, (position - timeline.start_us) / 1e6), 6),
                playing=session.thread is not None,
                speed=session.speed,
                has_map=has_map,
                map_at_t=has_map,
                first_map_s=(
                    None if first_map is None else round((first_map - timeline.start_us) / 1e6, 6)
                ),
                message=message,
            )

    def events(self) -> ReplayEvents:
        """The open recording's timeline markers (`server.recording.replay_events`).

        Raises:
            ReplayError: 409 when nothing is open.
        """
        with self._lock:
            return self._require().events

    @property
    def name(self) -> str | None:
        with self._lock:
            return None if self._session is None else self._session.name

    def stage(self) -> ReplayStage | None:
        """The stage shown (for tests and the REST view of the replay state)."""
        with self._lock:
            return None if self._session is None else self._session.stage

    # -- the event loop -----------------------------------------------------------------------

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        """The loop the stages' tickers run on (the app's)."""
        self.loop = loop

    def tick(self) -> None:
        """Notice the end of the recording; send the position while playing."""
        with self._lock:
            session = self._session
            if session is None or session.thread is None:
                return
            if not session.thread.is_alive():
                self._stop_player(session)
        self._publish()

    async def run_ticker(self) -> None:
        """`tick` every TICK_PERIOD_S forever (cancel the task to stop)."""
        while True:
            self.tick()
            await asyncio.sleep(TICK_PERIOD_S)

    # -- helpers ------------------------------------------------------------------------------

    def _require(self) -> _Session:
        if self._session is None:
            raise ReplayError(409, "no recording is open for replay")
        return self._session

    def _stage_at(self, timeline: Timeline, poses: PoseHistory, t_s: float) -> ReplayStage:
        """A new stage holding the recorded state at `t_s` (not shown yet)."""
        stage = ReplayStage(self.settings, self.views.hub)
        try:
            fill_stage(stage, timeline, poses, t_s, self.settings.wheel_buffer_samples)
        except BaseException:
            stage.close()
            raise
        return stage

    def _seek(self, session: _Session, t_s: float) -> None:
        stage = self._stage_at(session.timeline, session.poses, t_s)
        old, session.stage = session.stage, stage
        self._show(stage)
        old.close()
        session.position_us = session.timeline.timestamp_us(t_s)

    def _show(self, stage: ReplayStage) -> None:
        self.views.show(stage.broadcast)
        if self.loop is not None:
            coroutine = stage.broadcast.run_ticker()
            stage.ticker = asyncio.run_coroutine_threadsafe(coroutine, self.loop)

    def _start_player(self, session: _Session) -> None:
        if session.position_us >= session.timeline.end_us:
            return  # at the end: nothing to play
        start_s = (session.position_us - session.timeline.start_us) / 1e6 + 1e-6
        config = ReplayConfig(speed=session.speed, start_s=start_s, prime=False)
        player = Player(session.timeline, session.stage.feed, config)
        thread = threading.Thread(target=_play, args=(player, session.name), daemon=True)
        session.player, session.thread = player, thread
        thread.start()

    def _stop_player(self, session: _Session) -> None:
        player, thread = session.player, session.thread
        if player is None or thread is None:
            return
        player.stop()
        thread.join()
        session.stage.dropped_commands += sum(player.stats.dropped_commands.values())
        if player.position_us is not None:
            session.position_us = max(session.position_us, player.position_us)
        session.player = session.thread = None

    def _position_us(self, session: _Session) -> int:
        player = session.player
        if player is not None and player.position_us is not None:
            return max(session.position_us, player.position_us)
        return session.position_us

    def _publish(self) -> ReplayFrame:
        frame = self.frame()
        self.views.publish_fact("replay", encode(frame))
        return frame


def fill_stage(
    stage: ReplayStage, timeline: Timeline, poses: PoseHistory, t_s: float, wheel_samples: int
) -> None:
    """Put the recorded state at `t_s` into a fresh stage (see the module doc)."""
    t_us = timeline.timestamp_us(t_s)
    at = poses.at(t_us)
    state = stage.state
    with state.lock:
        state.poses.update(at.poses)
        for source, points in at.trajectories.items():
            state.trajectories[source].points.extend(points)
        state.truth_alignment = at.alignment
    channels = [
        c for c in timeline.channels if c not in POSE_CHANNELS and not is_command_channel(c)
    ]
    latest = {c: timeline.last_headers(c, t_s, 1) for c in channels}
    for channel in sorted(channels, key=lambda c: latest[c][0].timestamp_us if latest[c] else 0):
        if channel == ch.WHEEL_TELEMETRY:
            since_us = timeline.timestamp_us(t_s - WHEELS_WINDOW_S)
            headers = timeline.last_headers(channel, t_s, wheel_samples)
            window = [h for h in headers if h.timestamp_us >= since_us]
            samples = wheel_samples_of(timeline, window)
            with state.lock:
                state.wheels.extend(samples)
                state.wheels_total += len(samples)
            if samples:  # the inspector's history too, spaced as recorded, ending now
                now_s, last_t = time.time(), samples[-1].t
                for sample in samples[-state.messages.history :]:
                    state.messages.record(channel, sample, now_s - (last_t - sample.t))
            stats = stage.bus.stats.setdefault(channel, ChannelStats())
            # the window's messages that are not wheel_telemetry_t (those before it are not read)
            stats.decode_errors += len(window) - len(samples)
        elif channel in FIRST_AFTER_CHANNELS and not latest[channel]:
            _feed_first_after(stage, timeline, channel, t_s)
        else:
            scan = _feed_latest_good(stage, timeline, channel, t_s)
            if channel == ch.LIDAR and scan is not None:
                with state.lock:  # drawn at the pose shown when it was received
                    state.scan_pose = poses.best_at(scan.timestamp_us)
    stage.forget_arrivals()


def wheel_samples_of(timeline: Timeline, headers: list[EventHeader]) -> list[WheelTelemetry]:
    """The WHEEL_TELEMETRY samples of `headers`, decoded at once (numpy): what the intake's
    codec gives for each, without a round trip per message; others than wheel_telemetry_t
    are left out."""
    good = [h for h in headers if h.data_size == _WHEELS_RECORD.itemsize]
    blob = b"".join(timeline.read(h).data for h in good)
    records = np.frombuffer(blob, dtype=_WHEELS_RECORD)
    records = records[records["fingerprint"] == wheel_telemetry_t._get_packed_fingerprint()]
    values = records["values"].astype(np.float64).tolist()
    return [
        WheelTelemetry(utime / 1e6, (v[0], v[1]), (v[2], v[3]), (v[4], v[5]), (v[6], v[7]))
        for utime, v in zip(records["utime"].tolist(), values, strict=True)
    ]


def _feed_latest_good(
    stage: ReplayStage, timeline: Timeline, channel: str, t_s: float
) -> TimedMessage | None:
    """Feed the latest message of `channel` at or before `t_s` that the intake takes (a
    malformed one is counted and the one before it tried, up to FALLBACK_MESSAGES)."""
    stats = stage.bus.stats.get(channel)
    for header in reversed(timeline.last_headers(channel, t_s, FALLBACK_MESSAGES)):
        message = timeline.read(header)
        dropped = stats.dropped if stats is not None else 0
        stage.feed(channel, message.data)
        if stats is None or stats.dropped == dropped:
            return message
    return None


def _feed_first_after(stage: ReplayStage, timeline: Timeline, channel: str, t_s: float) -> None:
    """Feed the first message of `channel` after `t_s` that the intake takes (the first map of
    a recording shown from its start, not "no map yet"), up to FALLBACK_MESSAGES tried."""
    start_us = timeline.timestamp_us(t_s)
    tried = 0
    for header in timeline.headers_from(t_s):
        if header.channel != channel or header.timestamp_us < start_us:
            continue
        stats = stage.bus.stats.get(channel)
        dropped = stats.dropped if stats is not None else 0
        stage.feed(channel, timeline.read(header).data)
        stats = stage.bus.stats.get(channel)
        tried += 1
        if (stats is not None and stats.dropped == dropped) or tried >= FALLBACK_MESSAGES:
            return


def _check_time(t_s: float, duration_s: float) -> None:
    if not (math.isfinite(t_s) and 0.0 <= t_s <= duration_s + 1e-6):
        raise ReplayError(422, f"t_s must be 0 to {duration_s:.3f} s")


def _play(player: Player, name: str) -> None:
    try:
        player.run()
    except Exception:
        log.exception("replay of %s failed", name)
