"""Node supervision with stand-in long-running commands: start, crash and restart, stop, REST."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator

import psutil
import pytest
from fastapi.testclient import TestClient
from server_helpers import TEST_TOKEN, authorized_client, wait_for

from server.app import create_app
from server.core.config import NodeSpec, Settings
from server.supervision.supervisor import Supervisor, SupervisorPolicy

SLEEPER = [sys.executable, "-c", "import time; print('up', flush=True); time.sleep(600)"]
STUBBORN = [
    sys.executable,
    "-c",
    "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
    "print('up', flush=True); time.sleep(600)",
]
FAST_POLICY = SupervisorPolicy(
    backoff_initial_s=0.05, backoff_max_s=0.2, startup_grace_s=0.1, stop_timeout_s=0.5
)


async def until(predicate: object, timeout_s: float = 30.0) -> None:
    deadline = asyncio.get_running_loop().time() + timeout_s
    while not predicate():  # type: ignore[operator]
        if asyncio.get_running_loop().time() > deadline:
            raise AssertionError("condition not met")
        await asyncio.sleep(0.02)


def test_a_killed_node_comes_back_and_stop_is_final() -> None:
    async def scenario() -> None:
        changes: list[str] = []
        sup = Supervisor(
            [NodeSpec(name="worker", command=SLEEPER)],
            "udpm://239.255.76.67:1?ttl=0",
            FAST_POLICY,
            on_change=lambda nodes: changes.append(nodes[0].state),
        )
        await sup.start_all()
        node = sup.get("worker")
        await until(lambda: node.state == "running")
        first_pid = node.pid
        assert first_pid is not None
        os.kill(first_pid, signal.SIGKILL)
        await until(lambda: node.state == "running" and node.pid not in (None, first_pid))
        assert node.restarts == 1 and node.last_exit_code == -signal.SIGKILL
        assert "crashed" in changes and "restarting" in changes
        await until(lambda: "up" in node.log)
        await sup.stop("worker")
        assert node.state == "stopped" and node.pid is None
        await asyncio.sleep(0.3)  # no restart after a deliberate stop
        assert node.state == "stopped" and node.restarts == 1

    asyncio.run(scenario())


def test_sigterm_then_sigkill_for_a_node_that_ignores_sigterm() -> None:
    async def scenario() -> None:
        sup = Supervisor([NodeSpec(name="stubborn", command=STUBBORN)], "udpm://x", FAST_POLICY)
        await sup.start("stubborn")
        node = sup.get("stubborn")
        await until(lambda: "up" in node.log)
        await sup.stop("stubborn")
        assert node.last_exit_code == -signal.SIGKILL
        assert any("SIGKILL" in line for line in node.log)

    asyncio.run(scenario())


def test_a_node_that_cannot_start_backs_off_and_keeps_trying() -> None:
    async def scenario() -> None:
        failing = [sys.executable, "-c", "raise SystemExit(3)"]
        sup = Supervisor([NodeSpec(name="bad", command=failing)], "udpm://x", FAST_POLICY)
        await sup.start("bad")
        node = sup.get("bad")
        await until(lambda: node.restarts >= 3)
        assert node.last_exit_code == 3 and node.backoff_s == pytest.approx(0.2)
        await sup.stop_all()
        assert node.state == "stopped"

    asyncio.run(scenario())


def test_default_node_command_runs_botlab_node_on_the_servers_bus() -> None:
    argv = NodeSpec(name="slam", args=["--rate", "2"]).argv("udpm://239.255.76.67:7668?ttl=0")
    assert argv[1:] == [
        "-m",
        "botlab.cli",
        "node",
        "slam",
        "--lcm-url",
        "udpm://239.255.76.67:7668?ttl=0",
        "--rate",
        "2",
    ]


@pytest.fixture
def node_client(lcm_url: str) -> Iterator[TestClient]:
    settings = Settings(
        lcm_url=lcm_url,
        token=TEST_TOKEN,
        viser_enabled=False,
        nodes=[NodeSpec(name="worker", command=SLEEPER)],
        restart_backoff_initial_s=0.05,
        startup_grace_s=0.1,
        stop_timeout_s=1.0,
    )
    with authorized_client(create_app(settings)) as client:
        yield client


def test_rest_shows_and_controls_nodes_and_ws_reports_them(node_client: TestClient) -> None:
    client = node_client
    node = wait_for(lambda: (n := client.get("/api/nodes").json()[0])["state"] == "running" and n)
    assert node["name"] == "worker" and node["pid"] > 0
    os.kill(node["pid"], signal.SIGKILL)
    back = wait_for(
        lambda: (
            (n := client.get("/api/nodes/worker").json())["state"] == "running"
            and n["pid"] not in (None, node["pid"])
            and n
        )
    )
    assert back["restarts"] == 1 and any("exited" in line for line in back["log"]), back
    # the crash was raised as an alert with the exit and the last lines, inactive once the node
    # runs again but unacknowledged until the operator says so
    alerts = {a["key"]: a for a in client.get("/api/state").json()["alerts"]}
    crash = alerts["node:worker"]
    assert crash["level"] == "error" and crash["source"] == "supervisor" and crash["count"] == 1
    assert "crashed (killed by SIGKILL)" in crash["message"], crash
    assert "restart 1 in 0.05 s" in crash["message"] and crash["active"] is False
    assert "[supervisor] exited with code -9" in crash["detail"]
    assert crash["acknowledged"] is False
    assert client.post("/api/alerts/ack", json={"key": "node:worker"}).json() == {"acknowledged": 1}
    assert client.get("/api/alerts").json()[0]["acknowledged"] is True
    assert client.post("/api/alerts/ack", json={"key": "nope"}).status_code == 404
    # the log viewer's paging: lines after an index
    log = client.get("/api/nodes/worker/log").json()
    assert log["total"] >= 3 and log["first"] + len(log["lines"]) == log["total"]
    later = client.get(f"/api/nodes/worker/log?after={log['total']}").json()
    assert later["lines"] == [] and later["first"] == log["total"]
    stopped = client.post("/api/nodes/worker/stop").json()
    assert stopped["state"] == "stopped" and stopped["pid"] is None, stopped
    with client.websocket_connect("/ws") as ws:
        for _ in range(20):
            frame = ws.receive_json()
            if frame["type"] == "nodes":
                assert frame["nodes"][0]["state"] == "stopped"
                break
        else:
            raise AssertionError("no nodes frame")
    started = client.post("/api/nodes/worker/start").json()
    assert started["state"] in ("starting", "running"), started
    restarted = client.post("/api/nodes/worker/restart").json()
    assert restarted["state"] in ("starting", "running"), restarted
    assert client.post("/api/nodes/worker/explode").status_code == 422
    assert client.get("/api/state").json()["nodes"][0]["name"] == "worker"


PARENT = """
import asyncio, sys
from server.core.config import NodeSpec
from server.supervision.supervisor import Supervisor, SupervisorPolicy
async def main():
    cmd = [sys.executable, "-c", sys.argv[1]]
    sup = Supervisor([NodeSpec(name="n", command=cmd)], "udpm://x", SupervisorPolicy())
    await sup.start("n")
    while sup.get("n").pid is None:
        await asyncio.sleep(0.01)
    print(sup.get("n").pid, flush=True)
    await asyncio.sleep(600)
asyncio.run(main())
"""


PLAIN_NODE = "import time; time.sleep(600)"
HUNG_NODE = """
import signal, time
from botlab import lifeline
signal.signal(signal.SIGTERM, signal.SIG_IGN)  # its stop hangs, as the orphaned fake bot's did
lifeline.watch(lambda: None, grace_s=0.5)
time.sleep(600)
"""


@pytest.mark.parametrize("node", [PLAIN_NODE, HUNG_NODE], ids=["plain", "stop-hangs"])
def test_nodes_die_with_a_server_killed_by_sigkill(node: str) -> None:
    """Issue 19.7: a node whose SIGTERM does nothing dies too (the lifeline it watches)."""
    parent = subprocess.Popen(
        [sys.executable, "-c", PARENT, node], stdout=subprocess.PIPE, text=True
    )
    try:
        assert parent.stdout is not None
        node_pid = int(parent.stdout.readline())
        assert psutil.pid_exists(node_pid)
        time.sleep(1.0)  # the node is up (its SIGTERM ignored, its lifeline watched)
        parent.kill()
        parent.wait(10)
        wait_for(
            lambda: (
                not psutil.pid_exists(node_pid)
                or psutil.Process(node_pid).status() == psutil.STATUS_ZOMBIE
            )
        )
    finally:
        parent.kill()


def test_a_late_joiner_gets_current_uptimes(node_client: TestClient) -> None:
    wait_for(lambda: node_client.get("/api/nodes").json()[0]["state"] == "running")
    time.sleep(1.5)  # the node's last state change is now 1.5 s old
    with node_client.websocket_connect("/ws") as ws:
        uptimes = []
        for _ in range(30):
            frame = ws.receive_json()
            if frame["type"] == "nodes":
                uptimes.append(frame["nodes"][0]["uptime_s"])
                break  # the joiner's first nodes frame already shows the current uptime
    assert uptimes and uptimes[-1] >= 1.5, uptimes


def test_an_exit_in_words_and_the_log_tail_paged_by_index() -> None:
    from server.supervision.supervisor import LogTail, NodeExit, exit_code_text

    assert exit_code_text(-9) == "killed by SIGKILL" and exit_code_text(3) == "exit code 3"
    assert exit_code_text(None) == "could not start"
    crash = NodeExit("slam", -11, 12.34, 1, 0.5, ("Traceback", "boom"))
    assert (
        crash.message() == "node slam crashed (killed by SIGSEGV) after 12.3 s; restart 2 in 0.5 s"
    )
    assert NodeExit("slam", 1, 0.2, 0, None, ()).message().endswith("; not restarted")
    tail = LogTail(3)
    for k in range(5):
        tail.append(f"line {k}")
    assert tail.total == 5 and list(tail) == ["line 2", "line 3", "line 4"]
    assert tail.since(0, 100) == (2, ["line 2", "line 3", "line 4"])  # 0 and 1 are gone
    assert tail.since(4, 100) == (4, ["line 4"])
    assert tail.since(0, 1) == (4, ["line 4"])
    assert tail.since(9, 100) == (5, [])
