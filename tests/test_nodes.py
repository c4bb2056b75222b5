"""botlab.nodes: the stop flag, the loop and `run_node`, the same for every node."""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from botlab.bus import Bus
from botlab.nodes import NodeRecipe, run_node, run_nodes, spin, stop_on_signals
from server.cli_node import NODES, split_nodes

ROOT = Path(__file__).resolve().parents[1]

SIGNALS = (signal.SIGTERM, signal.SIGINT)


@pytest.mark.parametrize("sig", SIGNALS)
def test_signal_sets_the_stop_flag(sig: signal.Signals) -> None:
    with stop_on_signals() as stop:
        assert not stop.is_set()
        os.kill(os.getpid(), sig)
        assert stop.wait(5.0)


def test_previous_handlers_come_back_even_after_an_error() -> None:
    before = {sig: signal.getsignal(sig) for sig in SIGNALS}
    with pytest.raises(RuntimeError), stop_on_signals():
        assert signal.getsignal(signal.SIGTERM) is not before[signal.SIGTERM]
        raise RuntimeError("node crashed")
    assert {sig: signal.getsignal(sig) for sig in before} == before


class ScriptedNode:
    """A node whose passes are scripted: `passes` passes, then done (or a signal, or a crash)."""

    def __init__(self, bus: Bus, passes: int, *, signal_at: int = -1, crash_at: int = -1) -> None:
        self.bus = bus
        self.passes = passes
        self.signal_at = signal_at
        self.crash_at = crash_at
        self.spun = 0
        self.closed = False
        self.bus_running_at_close: bool | None = None

    def spin_once(self) -> bool:
        self.spun += 1
        if self.spun == self.signal_at:
            os.kill(os.getpid(), signal.SIGTERM)
        if self.spun == self.crash_at:
            raise RuntimeError("handler bug")
        return self.spun < self.passes

    def report(self) -> str:
        return f"spun {self.spun}"

    def close(self) -> None:
        self.closed = True


def test_run_node_spins_until_done_closes_and_exits_0(lcm_url: str) -> None:
    nodes: list[ScriptedNode] = []

    def build(bus: Bus) -> ScriptedNode:
        nodes.append(ScriptedNode(bus, passes=5))
        return nodes[-1]

    before = {sig: signal.getsignal(sig) for sig in SIGNALS}
    assert run_node("scripted", lcm_url, build) == 0
    (node,) = nodes
    assert node.spun == 5 and node.closed
    assert {sig: signal.getsignal(sig) for sig in SIGNALS} == before


def test_run_node_stops_on_sigterm(lcm_url: str) -> None:
    nodes: list[ScriptedNode] = []

    def build(bus: Bus) -> ScriptedNode:
        nodes.append(ScriptedNode(bus, passes=10**9, signal_at=3))
        return nodes[-1]

    assert run_node("scripted", lcm_url, build) == 0
    assert nodes[0].spun == 3 and nodes[0].closed


@pytest.mark.parametrize("error", [ValueError("--max-speed must be > 0"), OSError("no map")])
def test_run_node_refuses_bad_settings_with_exit_code_2(
    lcm_url: str, error: Exception, caplog: pytest.LogCaptureFixture
) -> None:
    def build(bus: Bus) -> ScriptedNode:
        raise error

    with caplog.at_level(logging.ERROR):
        assert run_node("scripted", lcm_url, build) == 2
    assert str(error) in caplog.text


def test_run_node_refuses_a_bus_that_does_not_open(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.ERROR):
        assert run_node("scripted", "nosuchprovider://", lambda bus: ScriptedNode(bus, 1)) == 2
    assert "could not open LCM" in caplog.text


def test_a_crashing_node_is_still_closed(lcm_url: str) -> None:
    nodes: list[ScriptedNode] = []

    def build(bus: Bus) -> ScriptedNode:
        nodes.append(ScriptedNode(bus, passes=10, crash_at=2))
        return nodes[-1]

    with pytest.raises(RuntimeError, match="handler bug"):
        run_node("scripted", lcm_url, build)
    assert nodes[0].closed


class WaitingNode(ScriptedNode):
    """A node whose passes wait on its bus, like a real node's loop."""

    def spin_once(self) -> bool:
        self.bus.handle(0.01)
        return super().spin_once()


def test_run_nodes_runs_each_node_on_its_own_bus_and_stops_all_when_one_is_done(
    lcm_url: str,
) -> None:
    nodes: dict[str, ScriptedNode] = {}

    def builder(name: str, passes: int) -> NodeRecipe:
        def build(bus: Bus) -> ScriptedNode:
            nodes[name] = WaitingNode(bus, passes=passes)
            return nodes[name]

        return NodeRecipe(name, lcm_url, build)

    before = {sig: signal.getsignal(sig) for sig in SIGNALS}
    assert run_nodes([builder("first", 10**9), builder("second", 5)]) == 0
    assert nodes["second"].spun == 5 and nodes["first"].spun >= 1
    assert nodes["first"].bus is not nodes["second"].bus
    assert all(n.closed for n in nodes.values())
    assert {sig: signal.getsignal(sig) for sig in SIGNALS} == before


def test_run_nodes_stops_every_node_on_sigterm(lcm_url: str) -> None:
    nodes: list[ScriptedNode] = []

    def build(passes: int, signal_at: int = -1) -> NodeRecipe:
        def make(bus: Bus) -> ScriptedNode:
            nodes.append(WaitingNode(bus, passes=passes, signal_at=signal_at))
            return nodes[-1]

        return NodeRecipe(f"n{len(nodes)}-{passes}", lcm_url, make)

    assert run_nodes([build(10**9, signal_at=3), build(10**9 + 1)]) == 0
    assert nodes[0].spun == 3 and all(n.closed for n in nodes)


def test_a_node_crashing_on_its_thread_stops_and_closes_all_and_raises(lcm_url: str) -> None:
    nodes: list[ScriptedNode] = []

    def recipe(name: str, crash_at: int) -> NodeRecipe:
        def build(bus: Bus) -> ScriptedNode:
            nodes.append(WaitingNode(bus, passes=10**9, crash_at=crash_at))
            return nodes[-1]

        return NodeRecipe(name, lcm_url, build)

    with pytest.raises(RuntimeError, match="handler bug"):
        run_nodes([recipe("main", -1), recipe("worker", 3)])
    assert all(n.closed for n in nodes) and len(nodes) == 2


def test_run_nodes_refuses_bad_settings_of_any_node_and_closes_those_built(
    lcm_url: str, caplog: pytest.LogCaptureFixture
) -> None:
    built: list[ScriptedNode] = []

    def good(bus: Bus) -> ScriptedNode:
        built.append(ScriptedNode(bus, passes=1))
        return built[-1]

    def bad(bus: Bus) -> ScriptedNode:
        raise ValueError("--rate-hz must be > 0")

    with caplog.at_level(logging.ERROR):
        assert run_nodes([NodeRecipe("a", lcm_url, good), NodeRecipe("b", lcm_url, bad)]) == 2
    assert "b: --rate-hz must be > 0" in caplog.text
    assert built[0].closed and built[0].spun == 0
    with pytest.raises(ValueError, match="differ"):
        run_nodes([NodeRecipe("a", lcm_url, good), NodeRecipe("a", lcm_url, good)])


def test_nodes_joined_by_plus_each_get_their_own_options() -> None:
    assert split_nodes("slam", ["--preset", "seed", "+", "planner", "+", "guidance", "-v"]) == [
        ("slam", ["--preset", "seed"]),
        ("planner", []),
        ("guidance", ["-v"]),
    ]
    assert split_nodes("planner", ["--planner", "astar"]) == [("planner", ["--planner", "astar"])]
    for bad in (["+"], ["+", "sim"], ["+", "slam"], ["+", "--preset"]):
        with pytest.raises(SystemExit):
            split_nodes("slam", bad)


def test_spin_reports_every_period_of_its_clock(
    lcm_bus: Bus, caplog: pytest.LogCaptureFixture
) -> None:
    now = [0.0]

    class Ticking(ScriptedNode):
        def spin_once(self) -> bool:
            now[0] += 0.4  # each pass takes 0.4 s of the fake clock
            return super().spin_once()

    node = Ticking(lcm_bus, passes=8)
    with caplog.at_level(logging.INFO, logger="botlab.nodes"):
        spin(node, threading.Event(), report_period_s=1.0, clock=lambda: now[0])
    reports = [r.getMessage() for r in caplog.records if r.name == "botlab.nodes"]
    # reports after passes 3 (1.2 s), 6 (2.4 s); pass 8 (3.2 s) ends the loop before its look
    assert reports == ["spun 3; bus dropped 0", "spun 6; bus dropped 0"]


WEB_STACK = ("fastapi", "starlette", "uvicorn", "pydantic", "viser")


def modules_loaded_by(*argv: str) -> set[str]:
    """The modules `botlab ARGV` has loaded once its parser is built and its node imported."""
    probe = (
        "import json, sys\n"
        "from botlab.cli import build_parser\n"
        "from server.cli_node import NODES, node_parser\n"
        f"argv = {list(argv)!r}\n"
        "args = build_parser(argv).parse_args(argv)\n"
        "node_parser(args.node).parse_args(args.node_args)\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize("name", sorted(NODES))
def test_botlab_node_loads_that_node_alone_and_no_web_stack(name: str) -> None:
    loaded = modules_loaded_by("node", name, "--lcm-url", "udpm://239.255.76.67:7667?ttl=0")
    assert NODES[name] in loaded
    others = {module for other, module in NODES.items() if other != name}
    if name == "explorer":
        others.discard("server.guidance.node")  # BotClock lives there until it gets a module
    assert loaded & others == set()
    assert loaded & set(WEB_STACK) == set()


def test_the_guidance_node_loads_no_compiled_kernels() -> None:
    loaded = modules_loaded_by("node", "guidance")
    assert {"numba", "scipy", "llvmlite"} & loaded == set()


def test_botlab_node_joined_by_plus_runs_both_in_one_process_and_stops_cleanly(
    lcm_url: str, lcm_bus: Bus
) -> None:
    from botlab.channels import EXPLORATION_CMD, EXPLORATION_STATUS, GUIDANCE_STATUS
    from botlab.cli import command
    from lcmtypes import exploration_cmd_t

    seen: list[str] = []
    lcm_bus.subscribe_raw(f"{GUIDANCE_STATUS}|{EXPLORATION_STATUS}", lambda ch, _d: seen.append(ch))
    argv = command(
        "node", *("guidance", "--lcm-url", lcm_url, "+", "explorer", "--lcm-url", lcm_url)
    )
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        cmd = exploration_cmd_t()
        cmd.command = exploration_cmd_t.STOP
        for _ in range(200):  # up to ~20 s for the interpreter and its imports
            lcm_bus.publish(EXPLORATION_CMD, cmd)  # the explorer answers a command with status
            lcm_bus.handle_pending(0.1)
            if {GUIDANCE_STATUS, EXPLORATION_STATUS} <= set(seen) or proc.poll() is not None:
                break
        assert {GUIDANCE_STATUS, EXPLORATION_STATUS} <= set(seen)
    finally:
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, out.decode()
    text = out.decode()
    assert "guidance node stopped" in text and "explorer node stopped" in text


def test_the_stop_handler_never_blocks_even_when_it_interrupts_set(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Issue 19.7: SIGTERM arriving while the main thread is inside the flag's own `set` (where
    `threading.Event` holds its lock) sets it and returns: the handler takes no lock."""
    real_write = os.write
    writes: list[int] = []

    def write(fd: int, data: bytes) -> int:
        writes.append(fd)
        if len(writes) == 1:
            signal.raise_signal(signal.SIGTERM)  # the handler runs here, inside set()
        return real_write(fd, data)

    with stop_on_signals() as stop:
        monkeypatch.setattr(os, "write", write)
        stop.set()
        monkeypatch.undo()
        assert stop.is_set() and len(writes) == 2
        assert stop.wait(0.0)


def test_a_lifeline_cut_stops_the_node_then_ends_it() -> None:
    from botlab import lifeline

    line = lifeline.Lifeline()
    asked: list[str] = []
    ended: list[int] = []
    env = line.child_env({})
    thread = lifeline.watch(lambda: asked.append("stop"), grace_s=0.0, env=env, exit=ended.append)
    assert thread is not None and thread.is_alive()
    os.close(line.write_fd)  # the parent dies: its end of the pipe closes
    thread.join(5.0)
    assert asked == ["stop"] and ended == [lifeline.EXIT_PARENT_GONE]
    os.close(line.read_fd)
    assert lifeline.watch(lambda: None, env={}) is None
