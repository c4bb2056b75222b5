"""Fan-out to websocket clients: the set of per-client outboxes, and map frames rendered once.

Blind to what frames mean (`server.feed.broadcast` decides what to send when): `broadcast(frame,
key)` puts a frame in every client's outbox (latest wins per key). Map frames travel as
`MapUpdate`s and are rendered (zlib) when a client's sender is ready, from the grids of the
state shown (`show`: the live state, or a replay stage's); renders are cached per (state
shown, layer, version, rectangle), so clients in step share one compression. Safe to call from
any thread; the hub shares the live state's lock, so a new client's snapshot and the updates
never interleave.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Iterable

from server.feed.outbox import Frame, MapUpdate, Outbox
from server.station.state import GroundState
from server.wire.protocol import MapHeader, Rect, encode_map_frame

RENDER_CACHE_SIZE = 16


class Hub:
    """The connected clients of one app."""

    def __init__(self, state: GroundState, max_frames: int = 512) -> None:
        self.state = state
        self.max_frames = max_frames
        self._lock = state.lock
        self._clients: set[Outbox] = set()
        self._shown = state
        self._shown_id = 0
        self._render_cache: OrderedDict[
            tuple[int, str, int, Rect | None, tuple[Rect, ...]], bytes
        ] = OrderedDict()
        self.dropped_by_gone_clients = 0
        self._render_lock = threading.Lock()

    @property
    def clients(self) -> list[Outbox]:
        with self._lock:
            return list(self._clients)

    def connect(
        self,
        snapshot: Callable[[], Iterable[tuple[Frame, str | None]]],
        notify: Callable[[], None] | None = None,
    ) -> Outbox:
        """A new client's outbox, primed with `snapshot()`'s (frame, key) pairs."""
        outbox = Outbox(self.max_frames, notify)
        with self._lock:
            for frame, key in snapshot():
                outbox.put(frame, key)
            self._clients.add(outbox)
        return outbox

    def disconnect(self, outbox: Outbox) -> None:
        with self._lock:
            if outbox in self._clients:
                self._clients.discard(outbox)
                self.dropped_by_gone_clients += outbox.dropped
        outbox.close()

    def show(self, state: GroundState) -> None:
        """Render map frames from `state`'s grids from now on."""
        with self._lock:
            self._shown = state
            self._shown_id += 1

    def reprime(self, snapshot: Callable[[], Iterable[tuple[Frame, str | None]]]) -> None:
        """Every client starts over: its pending frames are dropped, `snapshot()` put instead."""
        with self._lock:
            frames = list(snapshot())
            for outbox in self._clients:
                outbox.clear()
                for frame, key in frames:
                    outbox.put(frame, key)

    def broadcast(self, frame: Frame, key: str | None = None) -> None:
        """Send `frame` to every client; with `key`, latest wins."""
        for outbox in self.clients:
            outbox.put(frame, key)

    def broadcast_each(self, build: Callable[[Outbox], Frame], key: str) -> None:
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
                shown = self._shown
                layer = shown.map if update.layer == "map" else shown.cspace
                if layer is None:
                    return None
                rect = None if update.full else update.rect
                tiles = [] if rect is None else list(update.tiles) or [rect]
                key = (self._shown_id, update.layer, layer.version, rect, tuple(tiles))
                cached = self._render_cache.get(key)
                if cached is not None:
                    return cached
            height, width = layer.cells.shape
            header = MapHeader(
                layer=update.layer,
                generation=layer.generation,
                full=rect is None,
                t=layer.t,
                width=int(width),
                height=int(height),
                origin_x_m=layer.origin_x_m,
                origin_y_m=layer.origin_y_m,
                cell_size_m=layer.cell_size_m,
                tiles=tiles or [Rect(0, 0, int(width), int(height))],
            )
            data = encode_map_frame(header, layer.cells)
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
