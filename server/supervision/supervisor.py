"""Node supervision after procman's sheriff: start, stop, restart, watch, restart on crash.

Each node is a child process (its own session, so signals reach its children too) whose
stdout and stderr go to a bounded log tail. Children die with the server, even after kill -9:
a parent-death signal (SIGTERM) and a lifeline pipe they watch (`botlab.lifeline`). States:

    stopped --start--> starting --alive startup_grace_s--> running
    running/starting --exits while wanted--> crashed --backoff--> restarting --> starting
    any --stop--> stopped   (SIGTERM, then SIGKILL after stop_timeout_s)

The backoff doubles from `restart_backoff_initial_s` up to `restart_backoff_max_s` and is
reset after a run of `restart_stable_s`. Everything runs on the app's event loop.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import signal
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from botlab.lifeline import Lifeline, die_with_parent
from server.core.config import NodeSpec, Settings
from server.wire.protocol import NodeInfo, NodeState

log = logging.getLogger(__name__)

CRASH_LOG_LINES = 20
"""Log lines a crash report carries (the alert's detail)."""


@dataclass
class SupervisorPolicy:
    """Restart and stop timing (s); see `server.core.config.Settings` for the meanings."""

    restart_on_crash: bool = True
    backoff_initial_s: float = 0.5
    backoff_max_s: float = 10.0
    stable_s: float = 10.0
    startup_grace_s: float = 0.5
    stop_timeout_s: float = 3.0
    log_tail_lines: int = 400

    @classmethod
    def from_settings(cls, s: Settings) -> SupervisorPolicy:
        return cls(
            s.restart_on_crash,
            s.restart_backoff_initial_s,
            s.restart_backoff_max_s,
            s.restart_stable_s,
            s.startup_grace_s,
            s.stop_timeout_s,
            s.log_tail_lines,
        )


class LogTail(deque[str]):
    """The last `maxlen` output lines of a node, counting every line it ever appended."""

    def __init__(self, maxlen: int) -> None:
        super().__init__(maxlen=maxlen)
        self.total = 0
        """Lines appended so far; line i (from 0) is kept while i >= total - len(self)."""

    def append(self, line: str) -> None:
        super().append(line)
        self.total += 1

    def since(self, after: int, limit: int) -> tuple[int, list[str]]:
        """(index of the first line returned, the kept lines from index `after` on, at most
        the last `limit` of them); an index beyond the end returns no lines from `total` (the
        server restarted: the asker starts over there)."""
        first_kept = self.total - len(self)
        start = min(max(after, first_kept, self.total - max(0, limit)), self.total)
        return start, list(self)[start - first_kept :]


@dataclass
class Node:
    """One supervised process and its bookkeeping."""

    name: str
    argv: list[str]
    state: NodeState = "stopped"
    wanted: bool = False
    restarts: int = 0
    last_exit_code: int | None = None
    started_mono: float | None = None
    backoff_s: float = 0.0
    log: LogTail = field(default_factory=lambda: LogTail(400))
    proc: asyncio.subprocess.Process | None = None
    task: asyncio.Task[None] | None = None

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None and self.proc.returncode is None else None

    def uptime_s(self) -> float:
        if self.started_mono is None or self.state not in ("starting", "running"):
            return 0.0
        return time.monotonic() - self.started_mono

    def public(self) -> NodeInfo:
        """The node as the `nodes` frame and `GET /api/nodes` show it."""
        return NodeInfo(
            self.name,
            self.state,
            self.pid,
            self.restarts,
            round(self.uptime_s(), 1),
            self.last_exit_code,
        )


def exit_code_text(code: int | None) -> str:
    """An exit code in words: "exit code 1", "killed by SIGKILL", "could not start"."""
    if code is None:
        return "could not start"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


@dataclass(frozen=True)
class NodeExit:
    """A node whose process ended while it should have been running.

    Attributes:
        name: The node.
        exit_code: Its process's exit code (negative: the signal that killed it; None: it did
            not start).
        ran_s: How long it ran, s.
        restarts: Restarts after crashes so far.
        restart_in_s: When it is started again, s from now (None: it is not).
        log_tail: Its last output lines, oldest first.
    """

    name: str
    exit_code: int | None
    ran_s: float
    restarts: int
    restart_in_s: float | None
    log_tail: tuple[str, ...]

    def message(self) -> str:
        """What happened, in plain words."""
        then = (
            "not restarted"
            if self.restart_in_s is None
            else f"restart {self.restarts + 1} in {self.restart_in_s:g} s"
        )
        ran = f"after {self.ran_s:.1f} s"
        return f"node {self.name} crashed ({exit_code_text(self.exit_code)}) {ran}; {then}"


class Supervisor:
    """Keeps a set of named processes in their wanted state.

    Args:
        specs: The nodes (not started until `start_all` / `start`).
        lcm_url: Passed to nodes that use the default `botlab node` command.
        policy: Restart and stop timing.
        on_change: Called with `public()` of all nodes after every state change.
        on_exit: Called with a `NodeExit` when a wanted node's process ends (before its state
            becomes "crashed").
        sim_time: Start the worker nodes of the default command with `--sim-time` (the
            supervisor's own timing stays on the wall clock: a crashed sim must restart even
            though its clock stopped).
    """

    def __init__(
        self,
        specs: list[NodeSpec],
        lcm_url: str,
        policy: SupervisorPolicy | None = None,
        on_change: Callable[[list[NodeInfo]], object] | None = None,
        on_exit: Callable[[NodeExit], object] | None = None,
        *,
        sim_time: bool = False,
    ) -> None:
        self.policy = policy or SupervisorPolicy()
        self.on_change = on_change
        self.on_exit = on_exit
        self.nodes: dict[str, Node] = {}
        self._autostart: list[str] = []
        self._lifeline: Lifeline | None = None
        """The pipe every node watches (`botlab.lifeline`): they die with this process."""
        for spec in specs:
            node = Node(spec.name, spec.argv(lcm_url, sim_time=sim_time))
            node.log = LogTail(self.policy.log_tail_lines)
            self.nodes[spec.name] = node
            if spec.autostart:
                self._autostart.append(spec.name)

    def public(self) -> list[NodeInfo]:
        return [n.public() for n in self.nodes.values()]

    def get(self, name: str) -> Node:
        """The node called `name` (KeyError when unknown)."""
        return self.nodes[name]

    def _changed(self, node: Node, state: NodeState) -> None:
        if node.state != state:
            log.info("node %s: %s -> %s", node.name, node.state, state)
        node.state = state
        if self.on_change is not None:
            try:
                self.on_change(self.public())
            except Exception:
                log.exception("node change callback failed")

    async def start_all(self) -> None:
        for name in self._autostart:
            await self.start(name)

    async def start(self, name: str) -> Node:
        """Start a node (no-op when it is already wanted and alive)."""
        node = self.get(name)
        node.wanted = True
        if node.task is None or node.task.done():
            node.backoff_s = 0.0
            node.started_mono = None
            node.task = asyncio.create_task(self._keep(node), name=f"node:{name}")
            self._changed(node, "starting")
        return node

    async def stop(self, name: str) -> Node:
        """Stop a node: SIGTERM to its process group, SIGKILL after `stop_timeout_s`."""
        node = self.get(name)
        node.wanted = False
        task = node.task
        node.task = None
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
        await self._terminate(node)
        self._changed(node, "stopped")
        return node

    async def restart(self, name: str) -> Node:
        await self.stop(name)
        node = await self.start(name)
        return node

    async def stop_all(self) -> None:
        await asyncio.gather(*(self.stop(name) for name in self.nodes))
        if self._lifeline is not None:
            self._lifeline.close()
            self._lifeline = None

    async def _keep(self, node: Node) -> None:
        """Run the node's process, and again after each crash while it is wanted; a failure of
        the supervision itself is logged, shown as a crash and retried after the backoff."""
        while node.wanted:
            try:
                await self._keep_once(node)
                return
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                log.exception("supervising node %s failed", node.name)
                node.log.append(f"[supervisor] supervision failed: {exc!r}")
                self._changed(node, "crashed")
                await asyncio.sleep(max(node.backoff_s, self.policy.backoff_initial_s))

    async def _keep_once(self, node: Node) -> None:
        first = True
        while node.wanted:
            if not first:
                self._changed(node, "restarting")
                node.restarts += 1
            first = False
            code = await self._run_once(node)
            node.last_exit_code = code
            ran_s = time.monotonic() - (node.started_mono or time.monotonic())
            if not node.wanted:
                break
            node.log.append(f"[supervisor] exited with code {code} after {ran_s:.1f} s")
            restart = self.policy.restart_on_crash
            if restart:
                if ran_s >= self.policy.stable_s:
                    node.backoff_s = 0.0
                node.backoff_s = (
                    self.policy.backoff_initial_s
                    if node.backoff_s == 0.0
                    else min(node.backoff_s * 2, self.policy.backoff_max_s)
                )
            self._report_exit(node, code, ran_s, node.backoff_s if restart else None)
            self._changed(node, "crashed")
            if not restart:
                node.wanted = False
                break
            await asyncio.sleep(node.backoff_s)

    def _report_exit(
        self, node: Node, code: int | None, ran_s: float, restart_in_s: float | None
    ) -> None:
        if self.on_exit is None:
            return
        tail = tuple(list(node.log)[-CRASH_LOG_LINES:])
        report = NodeExit(node.name, code, ran_s, node.restarts, restart_in_s, tail)
        try:
            self.on_exit(report)
        except Exception:
            log.exception("node exit callback failed")

    async def _run_once(self, node: Node) -> int | None:
        if self._lifeline is None:
            self._lifeline = Lifeline()
        env = self._lifeline.child_env({**os.environ, "PYTHONUNBUFFERED": "1"})
        try:
            node.proc = await asyncio.create_subprocess_exec(
                *node.argv,
                stdin=asyncio.subprocess.DEVNULL,
                stdout=asyncio.subprocess.PIPE,
                stderr=asyncio.subprocess.STDOUT,
                env=env,
                start_new_session=True,
                preexec_fn=die_with_parent,
                pass_fds=(self._lifeline.read_fd,),
            )
        except OSError as exc:
            node.log.append(f"[supervisor] could not start {node.argv[0]}: {exc}")
            node.started_mono = time.monotonic()
            return None
        node.started_mono = time.monotonic()
        node.log.append(f"[supervisor] started pid {node.proc.pid}: {' '.join(node.argv)}")
        self._changed(node, "starting")
        reader = asyncio.create_task(self._read(node, node.proc))
        try:
            try:
                await asyncio.wait_for(node.proc.wait(), self.policy.startup_grace_s)
            except TimeoutError:
                self._changed(node, "running")
                await node.proc.wait()
            await reader
        except asyncio.CancelledError:
            reader.cancel()
            raise
        return node.proc.returncode

    @staticmethod
    async def _read(node: Node, proc: asyncio.subprocess.Process) -> None:
        assert proc.stdout is not None
        while True:
            line = await proc.stdout.readline()
            if not line:
                return
            node.log.append(line.decode(errors="replace").rstrip("\n"))

    async def _terminate(self, node: Node) -> None:
        proc = node.proc
        if proc is None or proc.returncode is not None:
            return
        self._signal(proc, signal.SIGTERM)
        try:
            await asyncio.wait_for(proc.wait(), self.policy.stop_timeout_s)
        except TimeoutError:
            node.log.append("[supervisor] no exit after SIGTERM; SIGKILL")
            self._signal(proc, signal.SIGKILL)
            await proc.wait()
        node.last_exit_code = proc.returncode
        node.log.append(f"[supervisor] stopped (exit code {proc.returncode})")

    @staticmethod
    def _signal(proc: asyncio.subprocess.Process, sig: signal.Signals) -> None:
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass
        except PermissionError:
            proc.send_signal(sig)
