"""Fan-out to websocket clients: one `Outbox` per client, sticky frames for late joiners.

`broadcast(frame, key)` puts a frame in every client's outbox (latest wins per key) and, for
sticky kinds (path, goal, pid, nodes, status, motion, poses, scan), remembers the last one so a
client connecting later gets it at once. Map frames travel as `MapUpdate`s and are rendered
(zlib) when a client's sender is ready; renders are cached per (layer, version, rectangle), so
clients in step share one compression. Safe to call from any thread.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable

from botlab.channels import CHANNELS
from server.frames import (
    CSPACE_TAG,
    MAP_TAG,
    POSE_SOURCES,
    PROTOCOL_VERSION,
    Rect,
    json_frame,
    map_frame,
    trajectory_frame,
)
from server.outbox import Frame, MapUpdate, Outbox
from server.state import GroundState, MapLayerState

RENDER_CACHE_SIZE = 16


class Hub:
    """The set of connected clients of one app."""

    def __init__(self, state: GroundState, max_frames: int = 512) -> None:
        self.state = state
        self.max_frames = max_frames
        self._lock = state.lock  # one lock with the state: snapshots and updates never interleave
        self._clients: set[Outbox] = set()
        self._sticky: OrderedDict[str, str] = OrderedDict()
        self._render_cache: OrderedDict[tuple[str, int, Rect | None], bytes] = OrderedDict()
        self.dropped_by_gone_clients = 0
        self._render_lock = threading.Lock()

    @property
    def clients(self) -> list[Outbox]:
        with self._lock:
            return list(self._clients)

    def connect(self, notify: Callable[[], None] | None = None) -> Outbox:
        """A new client's outbox, primed with `hello` and the whole current state."""
        outbox = Outbox(self.max_frames, notify)
        with self._lock:
            outbox.put(
                json_frame(
                    "hello",
                    version=PROTOCOL_VERSION,
                    server_time=time.time(),
                    channels=[c.name for c in CHANNELS],
                )
            )
            for source in POSE_SOURCES:
                points = self.state.trajectory(source)
                if points:
                    outbox.put(trajectory_frame(source, points))
            for key, frame in self._sticky.items():
                outbox.put(frame, key)
            if self.state.map is not None:
                outbox.put(MapUpdate("map", True), "map")
            if self.state.cspace is not None:
                outbox.put(MapUpdate("cspace", True), "cspace")
            self._clients.add(outbox)
        return outbox

    def disconnect(self, outbox: Outbox) -> None:
        with self._lock:
            if outbox in self._clients:
                self._clients.discard(outbox)
                self.dropped_by_gone_clients += outbox.dropped
        outbox.close()

    def broadcast(self, frame: Frame, key: str | None = None, *, sticky: bool = False) -> None:
        """Send `frame` to all clients; `key`: latest wins; `sticky`: replayed to joiners."""
        with self._lock:
            if sticky and key is not None and isinstance(frame, str):
                self._sticky[key] = frame
            clients = list(self._clients)
        for outbox in clients:
            outbox.put(frame, key)

    def broadcast_map(self, layer: MapLayerState, name: str) -> None:
        """A new version of the map or cspace layer: a full frame or its changed rectangle."""
        full = layer.changed is None
        update = MapUpdate("map" if name == "map" else "cspace", full, layer.changed)
        self.broadcast(update, name)

    def broadcast_each(self, build: Callable[[Outbox], str], key: str) -> None:
        """A frame built per client (e.g. `rates`, which carries that client's drop count)."""
        for outbox in self.clients:
            outbox.put(build(outbox), key)

    def render(self, update: MapUpdate) -> bytes | None:
        """The bytes of a pending map update from the current grid (None: no such layer).

        Thread-safe and meant to run off the event loop (compression takes milliseconds);
        concurrent calls for the same update compress once.
        """
        with self._render_lock:
            with self._lock:
                layer = self.state.map if update.layer == "map" else self.state.cspace
                if layer is None:
                    return None
                rect = None if update.full else update.rect
                key = (update.layer, layer.version, rect)
                cached = self._render_cache.get(key)
                if cached is not None:
                    return cached
            height, width = layer.cells.shape
            data = map_frame(
                MAP_TAG if update.layer == "map" else CSPACE_TAG,
                update.layer,
                layer.cells,
                full=rect is None,
                rect=Rect(0, 0, int(width), int(height)) if rect is None else rect,
                t=layer.t,
                origin_x_m=layer.origin_x_m,
                origin_y_m=layer.origin_y_m,
                cell_size_m=layer.cell_size_m,
            )
            with self._lock:
                self._render_cache[key] = data
                while len(self._render_cache) > RENDER_CACHE_SIZE:
                    self._render_cache.popitem(last=False)
            return data

    def client_stats(self) -> list[dict[str, int]]:
        """Per connected client: frames sent, dropped (replaced or overflowed), pending."""
        return [{"sent": c.sent, "dropped": c.dropped, "pending": len(c)} for c in self.clients]

    def ws_dropped_total(self) -> int:
        """Frames replaced or dropped in all outboxes, current and gone clients."""
        with self._lock:
            return self.dropped_by_gone_clients + sum(c.dropped for c in self._clients)
