"""What every LCM node's `run` shares: the bus, the stop signals, the loop and the exit code.

A node is built on a `Bus` and offers `spin_once` (one pass of its loop), `report` (a line of
counters) and `close` (last words); `run_node` does the rest, the same way for every node:

    def run(args: argparse.Namespace) -> int:
        return run_node("planner", args.lcm_url, lambda bus: PlannerNode(bus, ...))
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import os
import select
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from types import FrameType
from typing import Protocol

from botlab import lifeline
from botlab.bus import Bus, SharedLcm
from botlab.clock import WALL, Clock, sim_clock_on

log = logging.getLogger(__name__)

STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)

NODE_JOIN = "+"
"""Joins worker nodes that run in one process: `botlab node slam + planner`, and in a
supervised node's name (`planner+guidance+explorer`)."""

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


class Stop(Protocol):
    """What a loop polls to know it should end (`threading.Event` or `StopFlag`)."""

    def is_set(self) -> bool: ...

    def set(self) -> None: ...


class StopFlag:
    """A stop flag a signal handler may set. `threading.Event.set` takes the event's lock,
    which the main thread the handler interrupts may be holding (inside the event's own `set`
    or `wait`): the handler then waits on itself for ever, and the process ignores every later
    SIGTERM (an orphaned fake bot hung so, parent pid 1). This flag takes no lock: `set` is a
    bool and one byte into a non-blocking pipe that `wait` selects on."""

    def __init__(self) -> None:
        self._set = False
        self._read_fd, self._write_fd = os.pipe()
        os.set_blocking(self._write_fd, False)

    def is_set(self) -> bool:
        return self._set

    def set(self) -> None:
        """Safe in a signal handler and from any thread; never blocks."""
        self._set = True
        with contextlib.suppress(OSError):  # full (set many times already) or closed
            os.write(self._write_fd, b"x")

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until set or `timeout` s passed; whether it is set."""
        if self._set:
            return True
        try:
            select.select([self._read_fd], [], [], None if timeout is None else max(0.0, timeout))
        except (OSError, ValueError):  # closed: wait as a sleep would
            if timeout is not None and math.isfinite(timeout):
                time.sleep(max(0.0, timeout))
        return self._set

    def close(self) -> None:
        for fd in (self._read_fd, self._write_fd):
            with contextlib.suppress(OSError):
                os.close(fd)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[StopFlag]:
    """A stop flag that SIGTERM and SIGINT set while the block runs (the handler never blocks:
    `StopFlag`).

    The previous handlers come back when the block exits (normally or by an exception), so a
    node run in-process (tests, `botlab demo`) leaves the interpreter as it found it. Like
    `signal.signal`, it must be entered on the main thread.

    Yields:
        The event a node's loop polls (`while not stop.is_set(): ...`).
    """
    stop = StopFlag()

    def on_signal(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in STOP_SIGNALS}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        stop.close()


def spin(
    node: Node,
    stop: Stop,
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
    return run_nodes([NodeRecipe(name, lcm_url, build)], report_period_s=report_period_s)


@dataclass(frozen=True)
class NodeRecipe:
    """How to make one node of a process: its name (for the log), bus URL and builder."""

    name: str
    lcm_url: str
    build: Callable[[Bus], Node]


def run_nodes(recipes: Sequence[NodeRecipe], *, report_period_s: float = REPORT_PERIOD_S) -> int:
    """Run several nodes in this process, each on its own bus and thread, as `run_node` does one.

    One process holds the libraries once (numpy, numba's LLVM, ...) where one process per node
    would load them once per node. Each node keeps its own bus (its own queue of the messages
    it would get alone, its own counters) and loop, so none waits on another's handlers; the
    buses of the nodes on one URL share one LCM handle (`botlab.bus.SharedLcm`: one socket
    receiving the bus's packets instead of one per node; a node alone has a handle of its
    own). The first node spins on the main thread. The process stops on SIGTERM / SIGINT, when
    a node is done, or when one crashes (its exception is raised once every node is closed, so
    a supervisor sees the process fail and restarts it).

    Args:
        recipes: The nodes; their names must differ.
        report_period_s: Wall time between two log lines of each node's counters, s.

    Returns:
        0 after a clean stop, 2 when a bus does not open or a node refuses its settings (then
        none of them runs).
    """
    names = [r.name for r in recipes]
    if not recipes or len(set(names)) != len(names):
        raise ValueError(f"node names must be given and differ, got {names}")
    built: list[tuple[NodeRecipe, Bus, Node]] = []
    shared: dict[str, SharedLcm] = {}
    try:
        for recipe in recipes:
            url = recipe.lcm_url
            alone = [r.lcm_url for r in recipes].count(url) == 1
            if not alone and url not in shared:
                shared[url] = SharedLcm(url)
            bus = Bus(url) if alone else Bus(url, shared=shared[url])
            try:
                built.append((recipe, bus, recipe.build(bus)))
            except BaseException:
                bus.stop()
                raise
    except BUILD_ERRORS as exc:
        log.error("%s: %s", recipe.name, exc)
        _close_all(built)
        return 2
    except BaseException:
        _close_all(built)
        raise
    for recipe, _bus, _node in built:
        log.info("%s node on %s", recipe.name, recipe.lcm_url)
    errors: list[BaseException] = []
    for handle in shared.values():
        handle.start()  # every node has subscribed
    try:
        with stop_on_signals() as stop:
            lifeline.watch(stop.set)  # a supervised node stops when its supervisor dies
            threads = [
                threading.Thread(
                    target=_spin_until_stop,
                    args=(node, stop, errors, report_period_s),
                    name=f"node:{recipe.name}",
                    daemon=True,
                )
                for recipe, _bus, node in built[1:]
            ]
            for thread in threads:
                thread.start()
            try:
                _spin_until_stop(built[0][2], stop, errors, report_period_s)
            finally:
                stop.set()
                for thread in threads:
                    thread.join()
    finally:
        _close_all(built)
        for handle in shared.values():
            handle.stop()
    for recipe, bus, node in built:
        log.info(
            "%s node stopped: %s; bus dropped %d", recipe.name, node.report(), bus.dropped_total()
        )
    if errors:
        raise errors[0]
    return 0


def _spin_until_stop(
    node: Node, stop: Stop, errors: list[BaseException], report_period_s: float
) -> None:
    """`spin` the node; when it is done or raises, stop the others (the error is kept)."""
    try:
        spin(node, stop, report_period_s=report_period_s)
    except BaseException as exc:
        errors.append(exc)
        if threading.current_thread() is threading.main_thread():
            raise
    finally:
        stop.set()


def _close_all(built: Sequence[tuple[NodeRecipe, Bus, Node]]) -> None:
    """Every node's `close()`, then its bus's stop (each even when an earlier one fails)."""
    if not built:
        return
    (_recipe, bus, node), rest = built[0], built[1:]
    try:
        try:
            node.close()
        finally:
            bus.stop()
    finally:
        _close_all(rest)


def add_time_options(parser: argparse.ArgumentParser) -> None:
    """`--sim-time`, shared by every node's command line."""
    parser.add_argument(
        "--sim-time",
        action="store_true",
        help="run on the sim's clock (SIM_CLOCK of `botlab sim --publish-clock`), as a ROS 2 "
        "node with use_sim_time; default: the wall clock",
    )


def node_clock(args: argparse.Namespace, bus: Bus) -> Clock:
    """The clock a node built from `args` runs on: the sim's (`--sim-time`) or the wall's."""
    return sim_clock_on(bus) if getattr(args, "sim_time", False) else WALL
