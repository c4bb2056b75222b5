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
from botlab.nodes import run_node, spin, stop_on_signals
from server.cli_node import NODES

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
