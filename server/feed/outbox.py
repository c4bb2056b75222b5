"""A websocket client's outbox: latest-wins slots per kind, queued frames, counted drops.

Like viser's redundancy keys and foxglove's per-client state: a producer (the LCM thread, the
event loop) puts frames under a key; a frame under a key that is still unsent replaces the
older one in place (the older one is counted as dropped). Frames put with `key=None` are all
kept in order, up to `max_frames`; beyond that the oldest queued frame is dropped and counted.
Map updates are not replaced but merged: the union of their rectangles is sent once, rendered
from the current grid when the client is ready for it. No socket here: it is tested alone.
"""

from __future__ import annotations

import itertools
import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

from server.wire.protocol import MapLayer, Rect


@dataclass(frozen=True)
class MapUpdate:
    """A pending map frame: which layer, and either the full grid or a rectangle of it (and
    the tiles within it that changed, when known: only they travel)."""

    layer: MapLayer
    full: bool
    rect: Rect | None = None
    tiles: tuple[Rect, ...] = ()

    def merge(self, newer: MapUpdate) -> MapUpdate:
        """One update covering both (a full one swallows rectangles; more than
        `MAX_FRAME_TILES` tiles become their bounding rectangle)."""
        if self.full or newer.full or self.rect is None or newer.rect is None:
            return MapUpdate(self.layer, True, None)
        rect = self.rect.union(newer.rect)
        tiles: tuple[Rect, ...] = ()
        if self.tiles and newer.tiles:
            tiles = tuple(dict.fromkeys(self.tiles + newer.tiles))
        return MapUpdate(self.layer, False, rect, tiles if len(tiles) <= MAX_FRAME_TILES else ())


MAX_FRAME_TILES = 256
"""Most tiles one map frame lists; more are sent as their bounding rectangle."""


Frame = str | bytes | MapUpdate


class Outbox:
    """Thread-safe pending frames of one client.

    Args:
        max_frames: Most frames held; the oldest queued (keyless) frames go first.
        notify: Called (from the putting thread) when the outbox becomes non-empty; it must
            be thread-safe, e.g. `loop.call_soon_threadsafe(event.set)`.
    """

    def __init__(self, max_frames: int = 512, notify: Callable[[], None] | None = None) -> None:
        self.max_frames = max_frames
        self.notify = notify
        self.dropped = 0
        self.sent = 0
        self._items: OrderedDict[str, Frame] = OrderedDict()
        self._lock = threading.Lock()
        self._seq = itertools.count()
        self._signalled = False
        self.closed = False

    def put(self, frame: Frame, key: str | None = None) -> None:
        """Add a frame; with `key`, replace (or, for map updates, merge into) the unsent one."""
        with self._lock:
            if self.closed:
                return
            if key is None:
                self._items[f"#{next(self._seq)}"] = frame
            elif key in self._items:
                old = self._items[key]
                if isinstance(old, MapUpdate) and isinstance(frame, MapUpdate):
                    frame = old.merge(frame)
                self._items[key] = frame
                self.dropped += 1
            else:
                self._items[key] = frame
            self._trim()
            wake = not self._signalled
            self._signalled = True
        if wake and self.notify is not None:
            self.notify()

    def _trim(self) -> None:
        while len(self._items) > self.max_frames:
            victim = next((k for k in self._items if k.startswith("#")), None)
            if victim is None:
                victim = next(iter(self._items))
            del self._items[victim]
            self.dropped += 1

    def pop(self) -> Frame | None:
        """The oldest pending frame, or None (then the next `put` notifies again)."""
        with self._lock:
            if not self._items:
                self._signalled = False
                return None
            _key, frame = self._items.popitem(last=False)
            self.sent += 1
            return frame

    def clear(self) -> int:
        """Forget the pending frames (counted as dropped: a new view replaces them); how many."""
        with self._lock:
            count = len(self._items)
            self._items.clear()
            self.dropped += count
            return count

    def close(self) -> None:
        """Refuse further frames and forget the pending ones."""
        with self._lock:
            self.closed = True
            self._items.clear()

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)
