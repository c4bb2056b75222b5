"""The LCM adapter every node uses: typed subscriptions that count what they drop.

A message that does not decode (wrong fingerprint, truncated bytes) or whose handler raises is
dropped and counted per channel; the node goes on. Rates are measured over a sliding window.
Handlers of one channel share one subscription and one decode. Nodes that share a process share
one LCM handle (`SharedLcm`), each on a bus of its own.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Generic, Protocol, TypeVar

import lcm

from botlab.channels import CHANNELS, DEFAULT_LCM_URL

log = logging.getLogger(__name__)

RATE_WINDOW_S = 2.0


T = TypeVar("T")
T_co = TypeVar("T_co", covariant=True)
T_contra = TypeVar("T_contra", contravariant=True)

_CHANNEL_TYPES = {c.name: c.type_name for c in CHANNELS}


class LcmMessage(Protocol):
    """What lcm-gen's Python classes offer."""

    def encode(self) -> bytes: ...


class Decoder(Protocol[T_co]):
    """Bytes → message: a `botlab.codec.Codec` (dataclasses) or an lcm-gen class."""

    def decode(self, data: bytes, /) -> T_co: ...


class Encoder(Protocol[T_contra]):
    """Message → bytes: a `botlab.codec.Codec`."""

    @property
    def type_name(self) -> str: ...

    def encode(self, value: T_contra, /) -> bytes: ...


def _check_type(channel: str, type_name: str | None) -> None:
    """Refuse a codec whose LCM type is not the one the channel table gives the channel."""
    expected = _CHANNEL_TYPES.get(channel)
    if expected is not None and type_name is not None and type_name != expected:
        raise TypeError(f"{channel} carries {expected}, not {type_name}")


@dataclass
class ChannelStats:
    """Counters of one subscribed channel."""

    received: int = 0
    decode_errors: int = 0
    handler_errors: int = 0
    arrivals: deque[float] = field(default_factory=lambda: deque(maxlen=2000))
    last_error: str = ""
    """Why the last dropped message was dropped ("" before any)."""
    last_size_bytes: int = 0
    """Size of the last message received, bytes."""

    @property
    def dropped(self) -> int:
        return self.decode_errors + self.handler_errors

    def rate_hz(self, now: float | None = None) -> float:
        """Messages per second over the last RATE_WINDOW_S of wall time (decays when quiet)."""
        now = time.monotonic() if now is None else now
        # tuple() copies atomically under the GIL; iterating the live deque while the LCM
        # thread appends to it can raise.
        recent = [t for t in tuple(self.arrivals) if now - t <= RATE_WINDOW_S]
        if len(recent) < 2:
            return 0.0
        return (len(recent) - 1) / max(now - recent[0], 1e-6)


DEFAULT_QUEUE_CAPACITY = 30
"""Messages LCM keeps waiting for one subscription unless told otherwise (LCM's default)."""


@dataclass
class _Fanout(Generic[T]):
    """One LCM subscription of `Bus.subscribe`: decode once, hand to every handler."""

    channel: str
    msg_type: Decoder[T]
    stats: ChannelStats
    handlers: tuple[Callable[[T], None], ...] = ()
    subscription: Any = None
    queue_capacity: int = DEFAULT_QUEUE_CAPACITY

    def on_message(self, _channel: str, data: bytes) -> None:
        stats = self.stats
        stats.received += 1
        stats.last_size_bytes = len(data)
        stats.arrivals.append(time.monotonic())
        try:
            msg = self.msg_type.decode(data)
        except Exception as exc:
            stats.decode_errors += 1
            stats.last_error = f"malformed: {exc}"
            log.debug("dropped malformed %s message: %s", self.channel, exc)
            return
        for handler in self.handlers:
            try:
                handler(msg)
            except Exception as exc:
                stats.handler_errors += 1
                stats.last_error = f"not handled: {exc}"
                log.exception("handler for %s failed; message dropped", self.channel)


RECV_BUF_BYTES = 4 * 1024 * 1024
"""Socket receive buffer asked for on udpm URLs. Every LCM socket receives every channel, and
the kernel's default (about 200 kB) is smaller than one 800 x 800 SLAM_MAP: without this, a
busy node loses the small messages (paths, statuses) that arrive during a map burst. The kernel
caps it at net.core.rmem_max."""


def with_receive_buffer(url: str) -> str:
    """`url` with `recv_buf_size` set, for udpm URLs that do not set it."""
    if not url.startswith("udpm://") or "recv_buf_size" in url:
        return url
    return f"{url}{'&' if '?' in url else '?'}recv_buf_size={RECV_BUF_BYTES}"


def open_lcm(url: str) -> lcm.LCM:
    """An LCM handle on `url` (with the large receive buffer); RuntimeError naming the URL."""
    try:
        return lcm.LCM(with_receive_buffer(url))
    except RuntimeError as exc:
        raise RuntimeError(f"could not open LCM at {url}: {exc}") from exc


class _ClosedLcm:
    """What a closed Bus holds instead of its LCM handle: it sends and receives nothing."""

    def __init__(self, url: str) -> None:
        self.url = url

    def subscribe(self, channel: str, handler: Callable[[str, bytes], None]) -> Any:
        raise RuntimeError(f"subscribing {channel} on a closed bus ({self.url})")

    def unsubscribe(self, subscription: Any) -> None:
        return None

    def publish(self, channel: str, data: bytes) -> None:
        log.debug("%s not sent: the bus (%s) is closed", channel, self.url)

    def handle_timeout(self, timeout_ms: int) -> int:
        time.sleep(timeout_ms / 1000)
        return 0


class _LcmHandle(Protocol):
    """What `Bus` uses of an `lcm.LCM` (also offered by `SharedLcm`'s endpoints)."""

    def subscribe(self, channel: str, handler: Callable[[str, bytes], None]) -> Any: ...
    def unsubscribe(self, subscription: Any) -> None: ...
    def publish(self, channel: str, data: bytes) -> None: ...
    def handle_timeout(self, timeout_ms: int) -> int: ...


class SharedLcm:
    """One LCM handle for the buses of several nodes in one process (`botlab.nodes.run_nodes`).

    Every LCM handle on a udpm URL has its own socket and receive thread, and each receives
    and parses every packet on the bus (about 450 a second from a bot), whatever it is
    subscribed to. Nodes that share a process share one handle instead: its thread (`start`)
    puts each message in the queue of every bus subscribed to its channel, and each node's
    loop takes its own messages from its own queue in `Bus.handle`, as it would from its own
    handle, so a node busy in a handler delays no other. A node still runs alone on its own
    `Bus(url)`.

    Args:
        url: LCM URL of the bus.
    """

    def __init__(self, url: str) -> None:
        self.url = url
        self._lc = open_lcm(url)
        self._publish_lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._channels: dict[str, _SharedChannel] = {}

    def endpoint(self) -> _SharedEndpoint:
        """A handle of its own for one bus (`Bus(url, shared=...)` takes one)."""
        return _SharedEndpoint(self)

    def _subscribe(self, channel: str, subscription: _SharedSubscription) -> None:
        """One LCM subscription per channel (or regex), whose messages go to every queue."""
        shared = self._channels.get(channel)
        if shared is None:
            shared = self._channels[channel] = _SharedChannel()
            shared.lcm_subscription = self._lc.subscribe(channel, shared.on_message)
        shared.subscriptions = (*shared.subscriptions, subscription)
        self._deepen(channel, subscription.capacity)

    def _deepen(self, channel: str, capacity: int) -> None:
        """The channel's LCM queue at least `capacity` deep (what its thread has not moved)."""
        shared = self._channels[channel]
        if capacity > shared.capacity:
            shared.capacity = capacity
            shared.lcm_subscription.set_queue_capacity(capacity)

    def _unsubscribe(self, channel: str, subscription: _SharedSubscription) -> None:
        shared = self._channels.get(channel)
        if shared is None:
            return
        shared.subscriptions = tuple(s for s in shared.subscriptions if s is not subscription)
        if not shared.subscriptions:
            self._lc.unsubscribe(shared.lcm_subscription)
            del self._channels[channel]

    def _publish(self, channel: str, data: bytes) -> None:
        with self._publish_lock:
            self._lc.publish(channel, data)

    def start(self) -> None:
        """Receive on a background thread until `stop()` (call it once every bus subscribed)."""
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._spin, name=f"lcm:{self.url}", daemon=True)
            self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            try:
                self._lc.handle_timeout(50)
            except OSError as exc:  # a wait interrupted by a signal
                log.debug("LCM wait interrupted: %s", exc)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None


@dataclass
class _SharedChannel:
    """The shared handle's one LCM subscription of a channel, and the buses' behind it."""

    subscriptions: tuple[_SharedSubscription, ...] = ()
    lcm_subscription: Any = None
    capacity: int = DEFAULT_QUEUE_CAPACITY

    def on_message(self, channel: str, data: bytes) -> None:
        """On the shared handle's thread."""
        for subscription in self.subscriptions:
            subscription.offer(channel, data)


class _SharedSubscription:
    """One bus's subscription on a `SharedLcm`: queues what arrives for that bus, up to its
    capacity, as LCM does (what comes while `capacity` messages wait is discarded)."""

    def __init__(self, endpoint: _SharedEndpoint, handler: Callable[[str, bytes], None]) -> None:
        self.endpoint, self.handler = endpoint, handler
        self.channel = ""
        self.capacity = DEFAULT_QUEUE_CAPACITY
        self.queued = 0
        """Messages queued (written by the shared handle's thread only)."""
        self.taken = 0
        """Messages taken from the queue (written by the bus's thread only)."""
        self.discarded = 0

    def set_queue_capacity(self, capacity: int) -> None:
        self.capacity = capacity
        self.endpoint.shared._deepen(self.channel, capacity)

    def offer(self, channel: str, data: bytes) -> None:
        if self.queued - self.taken >= self.capacity > 0:
            self.discarded += 1
            return
        self.queued += 1
        self.endpoint.queue.put((self, channel, data))


class _SharedEndpoint:
    """A bus's view of a `SharedLcm`: `lcm.LCM`'s calls, with a queue of its own."""

    def __init__(self, shared: SharedLcm) -> None:
        self.shared = shared
        self.queue: queue.SimpleQueue[tuple[_SharedSubscription, str, bytes]] = queue.SimpleQueue()

    def subscribe(self, channel: str, handler: Callable[[str, bytes], None]) -> _SharedSubscription:
        subscription = _SharedSubscription(self, handler)
        subscription.channel = channel
        self.shared._subscribe(channel, subscription)
        return subscription

    def unsubscribe(self, subscription: _SharedSubscription) -> None:
        self.shared._unsubscribe(subscription.channel, subscription)

    def publish(self, channel: str, data: bytes) -> None:
        self.shared._publish(channel, data)

    def handle_timeout(self, timeout_ms: int) -> int:
        """Hand the oldest waiting message to its handler (1), or 0 after `timeout_ms`."""
        try:
            if timeout_ms > 0:
                subscription, channel, data = self.queue.get(timeout=timeout_ms / 1000)
            else:
                subscription, channel, data = self.queue.get_nowait()
        except queue.Empty:
            return 0
        subscription.taken += 1
        subscription.handler(channel, data)
        return 1


class Bus:
    """A thin, counting wrapper around one `lcm.LCM` handle (or a `SharedLcm` endpoint).

    Args:
        url: LCM URL of the bus.
        shared: The process's shared handle on `url` to use instead of a handle of its own.
    """

    def __init__(self, url: str = DEFAULT_LCM_URL, *, shared: SharedLcm | None = None) -> None:
        self.url = url
        if shared is not None and shared.url != url:
            raise ValueError(f"a bus on {url} cannot share a handle on {shared.url}")
        self._lc: _LcmHandle = open_lcm(url) if shared is None else shared.endpoint()
        self.stats: dict[str, ChannelStats] = {}
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._publish_lock = threading.Lock()
        self._subscriptions: list[lcm.LCMSubscription] = []
        self._fanouts: dict[tuple[str, Decoder[Any]], _Fanout[Any]] = {}

    def subscribe(
        self,
        channel: str,
        msg_type: Decoder[T],
        handler: Callable[[T], None],
        *,
        queue_capacity: int | None = None,
    ) -> None:
        """Call `handler(decoded)` for every good message on `channel`.

        `msg_type` is a `botlab.codec.Codec` (the handler gets the dataclass) or, for tools that
        want the raw lcm-gen object, the lcm-gen class. A codec whose type is not the channel's
        (per `botlab.channels.CHANNELS`) is refused with TypeError.

        Handlers of one channel and codec share one LCM subscription: a message is received,
        counted and decoded once, then each handler gets the same decoded message (so none may
        change it) in the order they subscribed; one that raises does not keep it from the
        others. `queue_capacity` is as for `subscribe_raw` (a later handler's can only raise
        it).
        """
        _check_type(channel, getattr(msg_type, "type_name", None))
        fanout = self._fanouts.get((channel, msg_type))
        first = fanout is None
        if fanout is None:
            stats = self.stats.setdefault(channel, ChannelStats())
            fanout = _Fanout(channel, msg_type, stats)
            fanout.subscription = self._lc.subscribe(channel, fanout.on_message)
            self._subscriptions.append(fanout.subscription)
            self._fanouts[(channel, msg_type)] = fanout
        fanout.handlers = (*fanout.handlers, handler)
        if queue_capacity is not None and (first or queue_capacity > fanout.queue_capacity):
            fanout.queue_capacity = queue_capacity
            fanout.subscription.set_queue_capacity(queue_capacity)

    def subscribe_raw(
        self,
        channel: str,
        handler: Callable[[str, bytes], None],
        *,
        queue_capacity: int | None = None,
    ) -> None:
        """Call `handler(channel, bytes)` for every message; `channel` may be a regex.

        `queue_capacity`: messages LCM keeps waiting for this subscription before it drops the
        oldest (LCM's default is 30, under half a second of the bot's channels together; a
        subscriber that must see everything, like the recorder, asks for more).
        """
        subscription = self._lc.subscribe(channel, handler)
        self._subscriptions.append(subscription)
        if queue_capacity is not None:
            subscription.set_queue_capacity(queue_capacity)

    def publish(self, channel: str, msg: LcmMessage) -> None:
        with self._publish_lock:
            self._lc.publish(channel, msg.encode())

    def send(self, channel: str, codec: Encoder[T], value: T) -> None:
        """Publish the dataclass `value` with its codec (checked against the channel table)."""
        _check_type(channel, codec.type_name)
        self.publish_bytes(channel, codec.encode(value))

    def publish_bytes(self, channel: str, data: bytes) -> None:
        with self._publish_lock:
            self._lc.publish(channel, data)

    def handle(self, timeout_s: float) -> bool:
        """Dispatch at most one message; True if one was handled.

        A wait interrupted by a signal (lcm returns -1, e.g. SIGTERM during shutdown) counts as
        "nothing handled", so a node's loop can notice its stop flag instead of crashing.
        """
        try:
            return bool(self._lc.handle_timeout(max(0, int(timeout_s * 1000))) > 0)
        except OSError as exc:
            log.debug("LCM wait interrupted: %s", exc)
            return False

    def handle_pending(self, timeout_s: float = 0.0) -> int:
        """Dispatch every message already waiting (the first wait up to timeout_s)."""
        handled = 0
        while self.handle(timeout_s if handled == 0 else 0.0):
            handled += 1
        return handled

    def start(self) -> None:
        """Dispatch messages on a background thread until `stop()`."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._spin, name=f"lcm:{self.url}", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.handle(0.05)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def close(self) -> None:
        """Stop, and drop every subscription: LCM holds the handlers from C, where Python's
        garbage collector cannot see the cycle, so a bus is freed (its sockets closed) only
        after this. A process that opens many buses (tests) calls it; a node need not."""
        self.stop()
        for subscription in self._subscriptions:
            with contextlib.suppress(Exception):
                self._lc.unsubscribe(subscription)
        self._subscriptions.clear()
        self._fanouts.clear()
        # Whatever still holds this Bus (a logged traceback's frames do) must not hold the LCM
        # handle and its descriptors too: past 1024 of them LCM's select() corrupts memory.
        self._lc = _ClosedLcm(self.url)

    def dropped_total(self) -> int:
        return sum(s.dropped for s in self.stats.values())
