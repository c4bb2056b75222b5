"""What every LCM node's `run` shares: the bus, the stop signals, the loop and the exit code.

A node is built on a `Bus` and offers `spin_once` (one pass of its loop), `report` (a line of
counters) and `close` (last words); `run_node` does the rest, the same way for every node:

    def run(args: argparse.Namespace) -> int:
        return run_node("planner", args.lcm_url, lambda bus: PlannerNode(bus, ...))
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
import time
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Protocol

from botlab.bus import Bus

log = logging.getLogger(__name__)

STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)

REPORT_PERIOD_S = 10.0
"""Wall time between two log lines of a running node's counters, s."""

BUILD_ERRORS: tuple[type[Exception], ...] = (ValueError, OSError, RuntimeError)
"""What a node's settings or its bus raise when they cannot work (logged, exit code 2)."""


class Node(Protocol):
    """What `run_node` drives: one LCM node, built on its bus."""

    @property
    def bus(self) -> Bus:
        """The bus the node subscribes and publishes on."""
        ...

    def spin_once(self) -> bool:
        """Handle what arrived (waiting a little for it) and do what is due.

        Returns:
            False once the node is done (e.g. the duration it was given is over), else True.
        """
        ...

    def report(self) -> str:
        """One line of counters for the log."""
        ...

    def close(self) -> None:
        """Last words before the bus closes (e.g. a zero twist to the motors)."""
        ...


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


def spin(
    node: Node,
    stop: threading.Event,
    *,
    report_period_s: float = REPORT_PERIOD_S,
    clock: Callable[[], float] = time.monotonic,
) -> None:
    """Call `node.spin_once()` until `stop` is set or the node is done.

    Args:
        node: The node.
        stop: Set (by a signal or another thread) to stop.
        report_period_s: The node's `report()` is logged this often, s of `clock`.
        clock: Wall clock, s.
    """
    next_report = clock() + report_period_s
    while not stop.is_set() and node.spin_once():
        now = clock()
        if now >= next_report:
            log.info("%s; bus dropped %d", node.report(), node.bus.dropped_total())
            next_report = now + report_period_s


def run_node(
    name: str,
    lcm_url: str,
    build: Callable[[Bus], Node],
    *,
    report_period_s: float = REPORT_PERIOD_S,
) -> int:
    """Run one node in this process until SIGTERM / SIGINT or until it is done.

    Opens the bus at `lcm_url`, builds the node on it and spins it on this (the main) thread,
    logging its report every `report_period_s` and when it stops. On the way out, normal or
    not, the node's `close()` runs, the bus stops and the signal handlers are restored.

    Args:
        name: The node's name, for the log.
        lcm_url: LCM URL of the bus.
        build: Makes the node on the open bus; raises ValueError (or OSError, RuntimeError)
            for settings that cannot work.
        report_period_s: Wall time between two log lines of the node's counters, s.

    Returns:
        The exit code: 0 after a clean stop, 2 when the bus does not open or `build` refuses
        its settings (logged, not raised).
    """
    try:
        bus = Bus(lcm_url)
        node = build(bus)
    except BUILD_ERRORS as exc:
        log.error("%s: %s", name, exc)
        return 2
    log.info("%s node on %s", name, lcm_url)
    try:
        with stop_on_signals() as stop:
            spin(node, stop, report_period_s=report_period_s)
    finally:
        try:
            node.close()
        finally:
            bus.stop()
    log.info("%s node stopped: %s; bus dropped %d", name, node.report(), bus.dropped_total())
    return 0
