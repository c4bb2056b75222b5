"""What every LCM node's `run` shares: a stop flag set by SIGTERM/SIGINT."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """A stop flag that SIGTERM and SIGINT set while the block runs.

    The previous handlers come back when the block exits (normally or by an exception), so a
    node run in-process (tests, `botlab demo`) leaves the interpreter as it found it. Like
    `signal.signal`, it must be entered on the main thread.

    Yields:
        The event a node's loop polls (`while not stop.is_set(): ...`).
    """
    stop = threading.Event()

    def on_signal(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in STOP_SIGNALS}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
