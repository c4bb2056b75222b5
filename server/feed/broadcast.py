"""State -> frames -> every client's outbox: what is sent when (docs/ws-protocol.md).

`Broadcast` listens to the ground state. Immediate frames (scan, map, path, goal, pid, motion,
nodes, alerts, trajectory resets and corrections) go out from the updating thread as the state
changes.
Throttled ones go out from `run_ticker` on the event loop: `pose` per source at most
`ws_pose_rate_hz`, `wheels` batches at `ws_wheels_rate_hz`, `status` at most
`ws_status_rate_hz` and only on change, `rates` every `ws_rates_period_s`; with no client
connected the ticker looks only every `IDLE_TICK_S`.
A new client gets `hello` and the whole current state, built from the state (`connect`).

While a replay is shown (`server.feed.views`), the live broadcast is `muted`: it sends only the
server's own facts (`SERVER_FACTS`: nodes, alerts), and a replay stage's broadcast, made with
`server_facts=False`, sends everything else from the recording's state.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable, Iterator, Mapping

from botlab.bus import ChannelStats
from botlab.channels import CHANNELS
from server.core.config import Settings
from server.feed.hub import Hub
from server.feed.outbox import Frame, MapUpdate, Outbox
from server.model.alerts import AlertLevel
from server.station.state import Change, GroundState
from server.wire.protocol import (
    POSE_SOURCES,
    PROTOCOL_VERSION,
    AlertsFrame,
    GoalFrame,
    HelloFrame,
    MapLayer,
    MotionFrame,
    NodesFrame,
    PathFrame,
    PidFrame,
    PoseFrame,
    PoseSource,
    RatesFrame,
    ScanFrame,
    TrajectoryFrame,
    TrajectoryReason,
    WheelsFrame,
    encode,
)

log = logging.getLogger(__name__)

Keyed = tuple[Frame, str | None]
IDLE_TICK_S = 0.25
"""The throttled frames' ticker period while no client is connected, s (the first pose, wheels
and status frames after a client connects come at most this late; its snapshot at once)."""
SERVER_FACTS = frozenset({Change.NODES, Change.ALERTS})
"""Changes about the server itself rather than the bot: shown in the live and the replay view."""


def channel_rates(
    stats: Mapping[str, ChannelStats], now: float | None = None
) -> tuple[dict[str, float], dict[str, int]]:
    """Per-channel receive rate (Hz, `ChannelStats.rate_hz`) and dropped message counts."""
    now = time.monotonic() if now is None else now
    snapshot = dict(stats)
    rates = {name: round(s.rate_hz(now), 2) for name, s in snapshot.items()}
    return rates, {name: s.dropped for name, s in snapshot.items()}


class Broadcast:
    """Turns state changes into frames for every connected client.

    Args:
        state: The ground state it listens to (from `start` to `stop`).
        hub: The connected clients.
        settings: The throttled frames' rates.
        channel_stats: The bus's live per-channel counters (`Bus.stats`), for `rates`.
        server_facts: Send the state's nodes and alerts (False for a replay stage, whose
            state holds none: the live broadcast sends the server's).
    """

    def __init__(
        self,
        state: GroundState,
        hub: Hub,
        settings: Settings,
        channel_stats: Mapping[str, ChannelStats],
        *,
        server_facts: bool = True,
    ) -> None:
        self.state, self.hub, self.settings = state, hub, settings
        self.channel_stats = channel_stats
        self.server_facts = server_facts
        self.muted = False
        """Send only `SERVER_FACTS` (a replay is shown)."""
        self._pose_dirty: set[PoseSource] = set()
        self._wheels_sent = 0
        self._status_dirty = True
        self._last_status = ""
        self._immediate: dict[Change, Callable[[], Keyed]] = {
            Change.SCAN: self._scan,
            Change.PATH: self._path,
            Change.GOAL: self._goal,
            Change.PID: self._pid,
            Change.MOTION: self._motion,
            Change.NODES: self._nodes,
            Change.ALERTS: self._alerts,
            Change.MAP: lambda: self._map_update("map"),
            Change.CSPACE: lambda: self._map_update("cspace"),
        }

    def start(self) -> None:
        self.state.subscribe(self.on_change)

    def stop(self) -> None:
        self.state.unsubscribe(self.on_change)

    def on_change(self, change: Change, detail: str | None) -> None:
        """The state listener (called with the state's lock held)."""
        fact = change in SERVER_FACTS
        if (fact and not self.server_facts) or (self.muted and not fact):
            return
        if not self.hub.clients:
            return  # nobody to tell: a client that connects gets `snapshot()` (same lock)
        build = self._immediate.get(change)
        if build is not None:
            frame, key = build()
            self.hub.broadcast(frame, key)
        elif change == Change.POSE:
            self._pose_dirty.add(detail)  # type: ignore[arg-type]
        elif change == Change.STATUS:
            self._status_dirty = True
        elif change == Change.TRAJECTORY:
            self.hub.broadcast(*self._trajectory(detail, "reset"))  # type: ignore[arg-type]
        elif change == Change.CORRECTED:
            self.hub.broadcast(*self._trajectory(detail, "corrected"))  # type: ignore[arg-type]

    # -- frames of the current state (the state's lock held) ----------------------------------

    def _scan(self) -> Keyed:
        scan, pose = self.state.scan, self.state.scan_pose
        assert scan is not None
        return encode(ScanFrame.of(scan, pose)), "scan"

    def _path(self) -> Keyed:
        return encode(PathFrame(path=self.state.path)), "path"

    def _goal(self) -> Keyed:
        return encode(GoalFrame(goal=self.state.goal)), "goal"

    def _pid(self) -> Keyed:
        assert self.state.pid is not None
        return encode(PidFrame(gains=self.state.pid)), "pid"

    def _motion(self) -> Keyed:
        assert self.state.motion is not None
        return encode(MotionFrame(motion=self.state.motion)), "motion"

    def _nodes(self) -> Keyed:
        return encode(NodesFrame(nodes=list(self.state.nodes))), "nodes"

    def _alerts(self) -> Keyed:
        return encode(AlertsFrame(alerts=self.state.alerts())), "alerts"

    def _map_update(self, layer: MapLayer) -> Keyed:
        current = self.state.map if layer == "map" else self.state.cspace
        assert current is not None
        update = MapUpdate(layer, current.changed is None, current.changed, current.tiles)
        return update, layer

    def _trajectory(self, source: PoseSource, reason: TrajectoryReason) -> Keyed:
        """The kept trajectory of `source` (latest wins: a correction or reset supersedes the
        one before)."""
        points = self.state.trajectory(source)
        frame = TrajectoryFrame(source=source, points=points, reason=reason)
        return encode(frame), f"trajectory:{source}"

    def _pose(self, source: PoseSource) -> Keyed:
        return encode(PoseFrame(source=source, pose=self.state.poses[source])), f"pose:{source}"

    def snapshot(self) -> Iterator[Keyed]:
        """`hello` and the whole current state, as a new client gets it (lock held)."""
        s = self.state
        hello = HelloFrame(
            version=PROTOCOL_VERSION,
            server_time_s=time.time(),
            channels=[c.name for c in CHANNELS],
        )
        yield encode(hello), None
        for source in POSE_SOURCES:
            if s.trajectories[source].points:
                yield self._trajectory(source, "connect")
        for source in POSE_SOURCES:
            if source in s.poses:
                yield self._pose(source)
        present = {
            Change.SCAN: s.scan is not None,
            Change.PATH: True,
            Change.GOAL: True,
            Change.PID: s.pid is not None,
            Change.MOTION: s.motion is not None,
            Change.NODES: self.server_facts,
            Change.ALERTS: self.server_facts,
        }
        for change, shown in present.items():
            if shown:
                yield self._immediate[change]()
        yield encode(s.status), "status"
        for layer, current in (("map", s.map), ("cspace", s.cspace)):
            if current is not None:  # the whole grid, rendered when the client is ready
                yield MapUpdate(layer, True), layer  # type: ignore[arg-type]

    def connect(self, notify: Callable[[], None] | None = None) -> Outbox:
        """A new client's outbox, primed with `snapshot()`."""
        with self.state.lock:
            return self.hub.connect(lambda: list(self.snapshot()), notify)

    # -- throttled frames (event loop) -------------------------------------------------------

    def server_fact_frames(self) -> list[Keyed]:
        """The `nodes` and `alerts` frames of the state (a replay view's snapshot adds them)."""
        with self.state.lock:
            return [self._nodes(), self._alerts()]

    def flush_poses(self) -> None:
        if self.muted:
            return
        with self.state.lock:
            dirty, self._pose_dirty = self._pose_dirty, set()
            if not self.hub.clients:
                return
            for source in dirty:
                frame, key = self._pose(source)
                self.hub.broadcast(frame, key)

    def flush_wheels(self) -> None:
        if self.muted:
            return
        with self.state.lock:
            fresh = min(self.state.wheels_total - self._wheels_sent, len(self.state.wheels))
            self._wheels_sent = self.state.wheels_total
            if fresh <= 0 or not self.hub.clients:
                return
            samples = list(self.state.wheels)[-fresh:]
        self.hub.broadcast(encode(WheelsFrame(samples=samples)))

    def flush_status(self) -> None:
        if self.muted:
            return
        with self.state.lock:
            if not self._status_dirty or not self.hub.clients:
                return
            self._status_dirty = False
            status = self.state.status
        frame = encode(status)
        if frame != self._last_status:
            self._last_status = frame
            self.hub.broadcast(frame, "status")

    def flush_rates(self) -> None:
        if self.muted or not self.hub.clients:
            return  # the rates are for clients only (a joiner gets them within a period)
        rates, dropped = channel_rates(self.channel_stats)

        def build(outbox: Outbox) -> str:
            frame = RatesFrame(channels=rates, dropped=dropped, ws_dropped=outbox.dropped)
            return encode(frame)

        self.hub.broadcast_each(build, "rates")

    async def run_ticker(self) -> None:
        """Send the throttled frames forever (cancel the task to stop)."""
        s = self.settings
        periods = {
            "pose": 1.0 / s.ws_pose_rate_hz,
            "wheels": 1.0 / s.ws_wheels_rate_hz,
            "status": 1.0 / s.ws_status_rate_hz,
            "rates": s.ws_rates_period_s,
        }
        actions: dict[str, Callable[[], None]] = {
            "pose": self.flush_poses,
            "wheels": self.flush_wheels,
            "status": self.flush_status,
            "rates": self.flush_rates,
        }
        due = dict.fromkeys(periods, 0.0)
        step = min(periods.values())
        while True:
            now = time.monotonic()
            for kind, period in periods.items():
                if now >= due[kind]:
                    due[kind] = now + period
                    try:
                        actions[kind]()
                    except Exception as exc:
                        log.exception("sending %s frames failed", kind)
                        self.state.raise_alert(
                            f"server:{kind}",
                            AlertLevel.ERROR,
                            "server",
                            f"sending {kind} frames failed: {exc!r}",
                        )
            # Nobody connected: no frame is built, and waking 30 times a second to find that
            # out costs an idle robot's CPU; a client that connects gets its snapshot at once.
            await asyncio.sleep(step if self.hub.clients else max(step, IDLE_TICK_S))
