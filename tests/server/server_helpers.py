"""Helpers of the server tests: polling waits, an LCM recorder, TestClients with and without
the token, the app on a real uvicorn."""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any
from urllib.parse import urljoin

import uvicorn
from fastapi import FastAPI
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketTestSession

from botlab.bus import Bus
from server.app import create_app
from server.core.config import Settings


def wait_for(predicate: Callable[[], Any], timeout_s: float = 20.0) -> Any:
    """Poll `predicate` until it returns something truthy (or fail after `timeout_s`)."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"condition not met within {timeout_s} s")
        time.sleep(0.02)


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


@contextlib.contextmanager
def uvicorn_in_thread(settings: Settings, **config: Any) -> Iterator[int]:
    """The app of `settings` on a real uvicorn on 127.0.0.1 and `settings.port` (a free port
    when it is the default); yields the port, stops it on the way out."""
    port = free_port() if settings.port == Settings.model_fields["port"].default else settings.port
    app = create_app(settings.model_copy(update={"port": port}))
    server = uvicorn.Server(
        uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", **config)
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    wait_for(lambda: server.started, 30.0)
    try:
        yield port
    finally:
        server.should_exit = True
        thread.join(10.0)


class Recorder:
    """Collects the messages published on chosen channels (a background Bus)."""

    def __init__(self, bus: Bus) -> None:
        self.bus = bus
        self.got: dict[str, list[Any]] = {}

    def listen(self, channel: str, msg_type: Any) -> list[Any]:
        box = self.got.setdefault(channel, [])
        self.bus.subscribe(channel, msg_type, box.append)
        return box

    def wait(self, channel: str, count: int = 1, timeout_s: float = 20.0) -> list[Any]:
        return list(
            wait_for(lambda: len(self.got[channel]) >= count and self.got[channel], timeout_s)
        )


TEST_TOKEN = "test-token-0123456789"
"""The token of the test servers (`BOTLAB_TOKEN` in a real run)."""
BASE_URL = "http://127.0.0.1:8000"
"""TestClient's address: a Host header the server accepts (TestClient's own is `testserver`)."""


class LocalClient(TestClient):
    """A TestClient whose websockets go to `BASE_URL` too (Starlette's go to `testserver`)."""

    def websocket_connect(
        self, url: str, subprotocols: Sequence[str] | None = None, **kwargs: Any
    ) -> WebSocketTestSession:
        ws_base = BASE_URL.replace("http://", "ws://", 1)
        return super().websocket_connect(urljoin(ws_base, url), subprotocols, **kwargs)


def authorized_client(app: FastAPI, **options: Any) -> LocalClient:
    """A TestClient that sends the token as a script would (`Authorization: Bearer`)."""
    headers = {"Authorization": f"Bearer {TEST_TOKEN}"}
    return LocalClient(app, base_url=BASE_URL, headers=headers, **options)


def anonymous_client(app: FastAPI, **options: Any) -> LocalClient:
    """A TestClient without the token (a local script or page that does not know it)."""
    return LocalClient(app, base_url=BASE_URL, **options)


def receive_errors(ws: Any, count: int, max_frames: int = 60) -> list[dict[str, Any]]:
    """The first `count` `error` frames on `ws`, reading at most `max_frames` frames (the
    tickers' frames come between them; reading stops as soon as the errors are in)."""
    errors: list[dict[str, Any]] = []
    for _ in range(max_frames):
        frame = ws.receive_json()
        if frame["type"] == "error":
            errors.append(frame)
            if len(errors) == count:
                break
    return errors
