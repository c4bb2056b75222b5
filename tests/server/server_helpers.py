"""Helpers of the server tests: polling waits and an LCM recorder."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from botlab.bus import Bus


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
