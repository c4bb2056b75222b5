"""Live Foxglove: the bus served over Foxglove's WebSocket protocol (foxglove-sdk's server).

Foxglove connects to `ws://127.0.0.1:8765` and sees the same topics as an MCAP export
(`foxglove_convert`), live. The server binds loopback and is read-only: it advertises no
client-publish capability, so nothing from Foxglove reaches the bus.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import foxglove
from foxglove.websocket import WebSocketServer

from botlab.bus import Bus
from botlab.channels import DEFAULT_LCM_URL
from botlab.recording.foxglove_convert import FoxgloveConverter
from botlab.recording.foxglove_sink import FoxgloveSink

log = logging.getLogger(__name__)

DEFAULT_FOXGLOVE_PORT = 8765


@dataclass(frozen=True)
class FoxgloveLiveConfig:
    """The live endpoint.

    Attributes:
        host: Bind address (loopback unless you mean it: there is no authentication).
        port: WebSocket port (0: any free port; see `FoxgloveLive.port`).
        channels_regex: LCM channels served.
        laser_offset_x_m: Forward offset of the lidar from base_link, m.
        include_raw: Also serve the raw LCM channels (`/lcm/...`).
        name: Server name shown in Foxglove.
    """

    host: str = "127.0.0.1"
    port: int = DEFAULT_FOXGLOVE_PORT
    channels_regex: str = ".*"
    laser_offset_x_m: float = 0.0
    include_raw: bool = True
    name: str = "BotLab"


class FoxgloveLive:
    """Subscribes every channel of `lcm_url` and serves it to Foxglove until `stop()`."""

    def __init__(self, lcm_url: str = DEFAULT_LCM_URL, config: FoxgloveLiveConfig | None = None):
        self.lcm_url = lcm_url
        self.config = config or FoxgloveLiveConfig()
        self.converter = FoxgloveConverter(
            laser_offset_x_m=self.config.laser_offset_x_m, include_raw=self.config.include_raw
        )
        self._context = foxglove.Context()
        self._sink = FoxgloveSink(self._context)
        self._server: WebSocketServer | None = None
        self._bus: Bus | None = None
        self.handler_errors = 0

    @property
    def port(self) -> int:
        if self._server is None:
            raise RuntimeError("not started")
        return int(self._server.port)

    @property
    def url(self) -> str:
        return f"ws://{self.config.host}:{self.port}"

    @property
    def messages(self) -> dict[str, int]:
        """Messages logged per topic so far."""
        return dict(self._sink.messages)

    def start(self) -> None:
        """Open the bus and start the WebSocket server.

        Raises:
            RuntimeError: when the bus cannot be opened or the port cannot be bound.
        """
        cfg = self.config
        if cfg.host not in ("127.0.0.1", "::1", "localhost"):
            log.warning("Foxglove endpoint on %s: reachable beyond this machine", cfg.host)
        self._bus = Bus(self.lcm_url)
        try:
            self._server = foxglove.start_server(
                name=cfg.name, host=cfg.host, port=cfg.port, capabilities=[], context=self._context
            )
        except Exception as exc:
            self._bus = None
            raise RuntimeError(
                f"could not start the Foxglove server on port {cfg.port}: {exc}"
            ) from exc
        self._bus.subscribe_raw(cfg.channels_regex, self._on_message, queue_capacity=2000)
        self._bus.start()
        log.info("Foxglove live on %s (from %s)", self.url, self.lcm_url)

    def stop(self) -> None:
        if self._bus is not None:
            self._bus.stop()
            self._bus = None
        if self._server is not None:
            self._server.stop()
            self._server = None
        self._sink.close()

    def _on_message(self, channel: str, data: bytes) -> None:
        time_ns = time.time_ns()
        try:
            self._sink.log_all(self.converter.convert(channel, data, time_ns), time_ns)
        except Exception:
            self.handler_errors += 1
            log.exception("Foxglove live: %s message dropped", channel)
