"""State -> frames -> every client's outbox: what is sent when (docs/ws-protocol.md).

`Broadcast` listens to the ground state. One table (`Broadcast.frames`) says, per kind of state
change, what the change sends and what a new client gets of it, so a new frame is one row.
Immediate frames (scan, map, path, goal, pid, motion, nodes, alerts, trajectory resets and
corrections) go out from the updating thread as the state changes.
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
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import cast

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


@dataclass(frozen=True)
class FrameRule:
    """What one kind of state change sends, and what a new client gets of it.

    Attributes:
        on_change: Called with the change's detail (the state's lock held): sends a frame at
            once, or marks a throttled one due.
        snapshot: The frames a new client gets, from the current state (none: nothing yet).
    """

    on_change: Callable[[str | None], None]
    snapshot: Callable[[], Iterable[Keyed]]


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
        self.frames = self._frame_rules()
        """Per kind of change, in the order a new client's snapshot lists them."""

    def _frame_rules(self) -> dict[Change, FrameRule]:
        s = self.state

        def at_once(build: Callable[[], Keyed], present: Callable[[], bool]) -> FrameRule:
            """A latest-wins frame sent on every change, in the snapshot when `present`."""
            return FrameRule(
                lambda _detail: self.hub.broadcast(*build()),
                lambda: [build()] if present() else [],
            )

        def trajectory(reason: TrajectoryReason) -> Callable[[str | None], None]:
            """The whole trajectory of the change's source again, for `reason`."""
            return lambda source: self.hub.broadcast(
                *self._trajectory(cast(PoseSource, source), reason)
            )

        def map_layer(layer: MapLayer) -> FrameRule:
            """The changed tiles at once; a new client gets the whole grid (rendered when it
            is ready)."""

            def whole() -> list[Keyed]:
                current = s.map if layer == "map" else s.cspace
                return [] if current is None else [(MapUpdate(layer, True), layer)]

            return FrameRule(lambda _detail: self.hub.broadcast(*self._map_update(layer)), whole)

        def facts() -> bool:
            return self.server_facts  # the live state's nodes and alerts, not a replay's

        return {
            Change.TRAJECTORY: FrameRule(
                trajectory("reset"),
                lambda: [
                    self._trajectory(p, "connect") for p in POSE_SOURCES if s.trajectories[p].points
                ],
            ),
            # a new client gets the corrected trajectory as the `trajectory` above
            Change.CORRECTED: FrameRule(trajectory("corrected"), lambda: []),
            Change.POSE: FrameRule(
                lambda source: self._pose_dirty.add(cast(PoseSource, source)),
                lambda: [self._pose(p) for p in POSE_SOURCES if p in s.poses],
            ),
            Change.SCAN: at_once(self._scan, lambda: s.scan is not None),
            Change.PATH: at_once(self._path, lambda: True),
            Change.GOAL: at_once(self._goal, lambda: True),
            Change.PID: at_once(self._pid, lambda: s.pid is not None),
            Change.MOTION: at_once(self._motion, lambda: s.motion is not None),
            Change.NODES: at_once(self._nodes, facts),
            Change.ALERTS: at_once(self._alerts, facts),
            Change.STATUS: FrameRule(self._mark_status, lambda: [(encode(s.status), "status")]),
            Change.MAP: map_layer("map"),
            Change.CSPACE: map_layer("cspace"),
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
        rule = self.frames.get(change)
        if rule is not None:  # the others (wheels, velocity) are read when they are sent
            rule.on_change(detail)

    def _mark_status(self, _detail: str | None) -> None:
        self._status_dirty = True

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
        hello = HelloFrame(
            version=PROTOCOL_VERSION,
            server_time_s=time.time(),
            channels=[c.name for c in CHANNELS],
        )
        yield encode(hello), None
        for rule in self.frames.values():
            yield from rule.snapshot()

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
