"""The clock a node runs on: one interface (`botlab.clock.Clock`), the wall's by default, the
sim's (`SIM_CLOCK`) under `--sim-time`; no node reads the wall clock itself."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import pytest

from bot.node import SimNode, SimNodeConfig
from botlab import channels, codec
from botlab.bus import Bus
from botlab.clock import WALL, SimClock, sim_clock_on
from botlab.messages import BotTime
from server.cli_node import NODES, node_parser

ROOT = Path(__file__).resolve().parents[1]
WALL_READS = {"monotonic", "monotonic_ns", "time", "time_ns", "sleep"}
"""`time.X` a node may not call: its time comes from its `time_source`."""
ALLOWED = {
    ("server/slam/node.py", "time"): "the date a checkpoint was written, for people",
}
"""Wall-clock reads that are not the node's timing, with why. `time.perf_counter` (how long a
computation took, for the log) is not a clock reading of the node and is allowed."""


def _wall_reads(path: Path) -> list[tuple[str, int]]:
    tree = ast.parse(path.read_text(), str(path))
    found = []
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id == "time"
            and node.attr in WALL_READS
        ):
            found.append((node.attr, node.lineno))
        if isinstance(node, ast.ImportFrom) and node.module == "time":
            found += [(a.name, node.lineno) for a in node.names if a.name in WALL_READS]
    return found


@pytest.mark.parametrize("name", sorted(NODES))
def test_no_node_reads_the_wall_clock_directly(name: str) -> None:
    path = ROOT / (NODES[name].replace(".", "/") + ".py")
    rel = str(path.relative_to(ROOT))
    reads = [(attr, line) for attr, line in _wall_reads(path) if (rel, attr) not in ALLOWED]
    assert reads == [], f"{rel} reads the wall clock (time.X, line): {reads}"


def test_the_scan_finds_a_wall_read(tmp_path: Path) -> None:
    bad = tmp_path / "node.py"
    bad.write_text("import time\nfrom time import sleep\n\ndef f():\n    return time.monotonic()\n")
    assert _wall_reads(bad) == [("sleep", 2), ("monotonic", 5)]


@pytest.mark.parametrize("name", sorted(NODES))
def test_a_node_runs_on_the_wall_clock_unless_told_sim_time(name: str) -> None:
    import importlib

    build = importlib.import_module(NODES[name]).build_node
    bus = Bus("memq://")
    try:
        wall = build(node_parser(name).parse_args(["--lcm-url", "memq://"]))(bus)
        assert wall.time_source is WALL
        sim = build(node_parser(name).parse_args(["--lcm-url", "memq://", "--sim-time"]))(bus)
        assert isinstance(sim.time_source, SimClock)
        assert sim.time_source.now_s() == 0.0, "zero before the first SIM_CLOCK, as in ROS"
        bus.send(channels.SIM_CLOCK, codec.BOT_TIME, BotTime(1_700_000_012.5))
        bus.handle_pending()
        assert sim.time_source.now_s() == 1_700_000_012.5
    finally:
        bus.close()


def test_the_sim_clock_never_goes_back_and_counts_what_it_refused() -> None:
    clock = SimClock()
    clock.set(10.0)
    clock.set(9.5)  # a reordered stamp
    clock.set(math.nan)
    assert clock.now_s() == 10.0
    assert (clock.stamps, clock.behind, clock.dropped) == (2, 1, 1)
    clock.set(10.02)
    assert clock.now_s() == 10.02


def test_the_sim_publishes_its_clock_after_the_step_s_messages_when_asked() -> None:
    bus = Bus("memq://")
    try:
        order: list[str] = []
        clock = sim_clock_on(bus)
        bus.subscribe(channels.SIM_CLOCK, codec.BOT_TIME, lambda _m: order.append("clock"))
        bus.subscribe(channels.TRUE_POSE, codec.POSE, lambda _m: order.append("pose"))
        sim = SimNode(SimNodeConfig(world="square", speed=0.0, publish_clock=True), bus)
        sim.step()
        bus.handle_pending()
        assert order and order[-1] == "clock" and "pose" in order
        assert clock.now_s() == pytest.approx(sim.bot.t)
        quiet = SimNode(SimNodeConfig(world="square", speed=0.0), bus)
        order.clear()
        quiet.step()
        bus.handle_pending()
        assert "clock" not in order, "no SIM_CLOCK unless --publish-clock"
    finally:
        bus.close()


def test_botlab_sim_publishes_its_clock_on_the_bus_for_sim_time_nodes(lcm_url: str) -> None:
    """Over LCM between processes: `botlab sim --publish-clock` at 4x, a `SimClock` following
    it runs at the sim's rate from the sim's epoch."""
    import subprocess
    import time

    from bot.cli import sim_command
    from bot.node import SIM_EPOCH_S

    bus = Bus(lcm_url)
    clock = sim_clock_on(bus)
    argv = sim_command(world="square", speed=4.0, lcm_url=lcm_url, extra_args=["--publish-clock"])
    sim = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60.0
        while clock.stamps < 10 and time.monotonic() < deadline:
            bus.handle(0.05)
        assert clock.stamps >= 10, "no SIM_CLOCK from botlab sim --publish-clock"
        t0_sim, t0_wall = clock.now_s(), time.monotonic()
        while time.monotonic() - t0_wall < 2.0:
            bus.handle(0.05)
        sim_s, wall_s = clock.now_s() - t0_sim, time.monotonic() - t0_wall
    finally:
        sim.terminate()
        sim.wait(timeout=10)
        bus.close()
    assert SIM_EPOCH_S <= t0_sim < SIM_EPOCH_S + 60.0
    assert sim_s > 0 and sim_s <= 4.0 * wall_s + 0.1, (sim_s, wall_s)
    assert clock.behind == 0 and clock.dropped == 0
