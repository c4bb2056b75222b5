"""Lockstep: the fake bot and the worker nodes in one process, stepped in turn on sim time.

Gazebo's lockstep for tests: the sim advances one step (`SimNodeConfig.chunk_s`, 20 ms) only
once every node has handled what the step sent and done what was due, so a run does not depend
on the machine's load or on other processes: the same seed gives the same trajectory, bit for
bit, on an idle machine, a loaded one, or beside another test worker, as fast as the CPU
allows (or no faster than `max_speed` times real time, when a person watches).

Everything shares one in-process bus (`memq://`): a step is the sim's step (it handles the
nodes' commands, advances, publishes its messages and then `SIM_CLOCK`), then the bus's
messages handed to every subscriber in the order they were published, then each node's due
work in a fixed order (SLAM, planner, guidance, explorer), on its own `SimClock` that follows
`SIM_CLOCK` (the nodes are built from their command lines with `--sim-time`, as `botlab node`
builds them). Their outputs reach the others at once and the sim at the next step. Nothing is
read from the wall clock, except by `max_speed`'s pacing.

The workbench's procedures run on a lockstep too (`LockstepWaits`): each of their waits for
the bot is one step, in the waiting thread, and their timeouts count sim time.

The real-time path (separate processes, UDP, the wall clock) stays covered by the tests that
run `botlab sim` and `botlab node` as processes.
"""

from __future__ import annotations

import importlib
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from bot.node import SimNode, SimNodeConfig
from botlab.bus import Bus
from botlab.nodes import Node
from server.cli_node import NODES, node_parser

MEMQ_URL = "memq://"


def _tick_of(node: Node) -> Callable[[], object]:
    """A node's due work at the current sim time, once its messages are handled."""
    from server.exploration.node import ExplorerNode
    from server.guidance.node import GuidanceNode
    from server.slam.node import SlamNode

    if isinstance(node, SlamNode):
        return lambda: node.spin_once(0.0)
    if isinstance(node, GuidanceNode | ExplorerNode):
        return lambda: node.tick(node.time_source.now_s())
    return lambda: None  # the planner answers from its handlers


@dataclass
class Stepped:
    """A node in the lockstep: its name, the node, its due work."""

    name: str
    node: Node
    tick: Callable[[], object]


class Lockstep:
    """The fake bot and `nodes` on one in-process bus, stepped together (module docstring).

    Args:
        sim: The fake bot's settings (its `speed`, `lcm_url` and `publish_clock` are set here).
        nodes: Worker nodes (names of `botlab node`), ticked in this order.
        node_args: More command-line options per node (`{"planner": ["--inflation-radius-m",
            "0.12"]}`).
        max_speed: No faster than this many times real time (0: as fast as the CPU allows).
    """

    def __init__(
        self,
        sim: SimNodeConfig,
        nodes: Sequence[str] = ("slam", "planner", "guidance"),
        *,
        node_args: dict[str, list[str]] | None = None,
        max_speed: float = 0.0,
    ) -> None:
        unknown = [n for n in nodes if n not in NODES]
        if unknown:
            raise ValueError(f"unknown nodes {unknown}; known: {sorted(NODES)}")
        if max_speed < 0:
            raise ValueError(f"max_speed must be ≥ 0, not {max_speed}")
        self.bus = Bus(MEMQ_URL)
        config = replace(sim, speed=0.0, lcm_url=MEMQ_URL, publish_clock=True)
        self.sim = SimNode(config, self.bus)
        self.max_speed = max_speed
        self.steps = 0
        self.nodes: list[Stepped] = []
        for name in nodes:
            module = importlib.import_module(NODES[name])
            argv = [*(node_args or {}).get(name, []), "--lcm-url", MEMQ_URL, "--sim-time"]
            node = module.build_node(node_parser(name).parse_args(argv))(self.bus)
            self.nodes.append(Stepped(name, node, _tick_of(node)))
        self._paced: tuple[float, float] | None = None

    @property
    def t(self) -> float:
        """Sim time, s."""
        return float(self.sim.bot.t)

    def node(self, name: str) -> Node:
        """The node called `name`."""
        return next(s.node for s in self.nodes if s.name == name)

    def step(self) -> None:
        """One step of the sim, then every node's handling and due work."""
        if self.max_speed > 0:
            self._pace()
        self.sim.step()
        self.bus.handle_pending()
        for stepped in self.nodes:
            stepped.tick()
            self.bus.handle_pending()
        self.steps += 1

    def run_for(self, sim_s: float, until: Callable[[], bool] | None = None) -> bool:
        """Step for `sim_s` of sim time, or until `until()` is true (checked after each step).

        Returns:
            Whether `until` came true.
        """
        end_s = self.t + sim_s
        while self.t < end_s - 1e-9:
            self.step()
            if until is not None and until():
                return True
        return False

    def _pace(self) -> None:
        if self._paced is None:
            self._paced = (self.t, time.monotonic())
        t0_sim, t0_wall = self._paced
        wait_s = t0_wall + (self.t - t0_sim) / self.max_speed - time.monotonic()
        if wait_s > 0:
            time.sleep(wait_s)

    def close(self) -> None:
        """Every node's last words, then the bus closed."""
        for stepped in self.nodes:
            stepped.node.close()
        self.bus.handle_pending()
        self.bus.close()


class LockstepWaits:
    """The workbench's waits on a lockstep (`server.workbench.node.Waits`): a wait is one step
    of `lockstep` (the sim's step, then its messages handed to every subscriber, the
    workbench's handlers among them, in the waiting thread); the time is sim time.

    So a procedure does what it does at the same sim time whatever the machine's load: the sim
    cannot run ahead of the workbench (`Workbench(lockstep.bus, waits=LockstepWaits(lockstep))`).
    One thread steps at a time (others wait their turn).
    """

    def __init__(self, lockstep: Lockstep) -> None:
        self.lockstep = lockstep
        self._lock = threading.Lock()

    def now_s(self) -> float:
        return self.lockstep.t

    def wait(self, cond: threading.Condition, timeout_s: float) -> None:
        """One step (whatever `timeout_s`: the caller checks again after each)."""
        with self._lock:
            self.lockstep.step()
