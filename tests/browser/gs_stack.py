"""A running ground station for the browser tests: the fake bot (`botlab sim`) and the server
(`botlab serve --no-nodes`) as real processes on the test's own LCM URL and free ports, plus a
SLAM_MAP publisher standing in for the SLAM node (the world map, at 1 Hz)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import threading
import time
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from botlab.cli import command

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"]
SOON_S = 20.0
"""How long a test waits for what must follow an action (a message, a dialog, a goal), s: the
answer is tested, not its speed, and on a loaded machine (a second worker, a CPU hog beside
it) one can take seconds. A wait returns as soon as its condition holds."""
SOON_MS = int(SOON_S * 1000)
"""`SOON_S` in ms, for playwright's timeouts."""
TOKEN = "browser-test-token-0123456789"
"""The stack's token (`BOTLAB_TOKEN` of the server), sent by `http_json` as a script would."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def http_json(url: str, method: str = "GET", body: Any = None, timeout: float = 15.0) -> Any:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, method=method)
    req.add_header("Authorization", f"Bearer {TOKEN}")
    if data is not None:
        req.add_header("Content-Type", "application/json")
    with urllib.request.urlopen(req, timeout=timeout) as resp:
        return json.loads(resp.read().decode() or "null")


def wait_for(predicate: Any, timeout_s: float, what: str, period_s: float = 0.1) -> Any:
    """Poll `predicate()` until it returns something truthy; fail with `what` on timeout."""
    deadline = time.monotonic() + timeout_s
    last_err: Exception | None = None
    while time.monotonic() < deadline:
        try:
            value = predicate()
            if value:
                return value
        except Exception as err:  # not up yet
            last_err = err
        time.sleep(period_s)
    raise AssertionError(f"timed out waiting for {what} (last error: {last_err!r})")


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen[bytes]
    log: Path

    def tail(self, n: int = 40) -> str:
        try:
            return "\n".join(self.log.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""

    def stop(self) -> None:
        if self.popen.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.popen.pid, signal.SIGTERM)
            try:
                self.popen.wait(timeout=8)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait(timeout=5)


def start_proc(name: str, cmd: list[str], log_dir: Path) -> Proc:
    log = log_dir / f"{name}.log"
    fh = log.open("wb")
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "BOTLAB_TOKEN": TOKEN}
    popen = subprocess.Popen(
        cmd, cwd=REPO, stdout=fh, stderr=subprocess.STDOUT, env=env, start_new_session=True
    )
    fh.close()
    return Proc(name, popen, log)


class MapPublisher:
    """Publishes the sim world as SLAM_MAP at `rate_hz` (what a running SLAM node would send)."""

    def __init__(self, lcm_url: str, world: str = "maze", rate_hz: float = 1.0) -> None:
        from bot.world import load_world
        from botlab.bus import Bus

        self.world = load_world(world)
        self.grid = self.world.to_occupancy_grid()
        """What is published; a test may replace it (the next publication carries it)."""
        self.bus = Bus(lcm_url)
        self.period_s = 1.0 / rate_hz
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="map-publisher", daemon=True)

    def start(self) -> MapPublisher:
        self._thread.start()
        return self

    def _run(self) -> None:
        from botlab.channels import SLAM_MAP
        from botlab.codec import grid_to_lcm

        while not self._stop.is_set():
            self.bus.publish(SLAM_MAP, grid_to_lcm(self.grid))
            self._stop.wait(self.period_s)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.bus.stop()


@dataclass
class Stack:
    lcm_url: str
    base_url: str
    viser_url: str
    procs: list[Proc] = field(default_factory=list)
    map_publisher: MapPublisher | None = None

    @property
    def page_url(self) -> str:
        """The dashboard URL `botlab serve` prints: the token in it becomes a cookie."""
        return f"{self.base_url}/?token={TOKEN}"

    @property
    def cookie_header(self) -> dict[str, str]:
        """The token cookie a browser holds after opening `page_url` (for the 3D view)."""
        port = self.base_url.rsplit(":", 1)[1]
        return {"Cookie": f"botlab-token-{port}={TOKEN}"}

    def api(self, path: str, method: str = "GET", body: Any = None) -> Any:
        return http_json(self.base_url + path, method, body)

    def logs(self) -> str:
        return "\n".join(f"--- {p.name} (rc {p.popen.poll()})\n{p.tail()}" for p in self.procs)

    def check_alive(self) -> None:
        for p in self.procs:
            if p.popen.poll() is not None:
                raise AssertionError(f"{p.name} exited early\n{self.logs()}")


@contextlib.contextmanager
def ground_station(
    lcm_url: str,
    log_dir: Path,
    *,
    seed: int = 7,
    world: str = "maze",
    viser: bool = True,
    nodes: str | None = None,
    speed: float = 1.0,
    publish_map: bool = True,
    serve_args: tuple[str, ...] = (),
    sim_args: tuple[str, ...] = (),
    sim_time: bool = False,
) -> Iterator[Stack]:
    """Fake bot + server (+ the map publisher) running; everything stopped on exit.

    `nodes`: comma-separated worker nodes for the server to supervise (default: none).
    `speed`: the sim's speed-up. `publish_map`: the world map stands in for SLAM's (turn it off
    when the slam node runs). `serve_args`: more options of `botlab serve`; `sim_args`: of
    `botlab sim` (`--no-lidar` where nothing uses the LIDAR: less CPU). `sim_time`: the server
    and its nodes on the sim's clock (`botlab serve --sim-time`, `botlab sim --publish-clock`).
    """
    if sim_time:
        serve_args, sim_args = (*serve_args, "--sim-time"), (*sim_args, "--publish-clock")
    port, viser_port = free_port(), free_port()
    stack = Stack(lcm_url, f"http://127.0.0.1:{port}", f"http://127.0.0.1:{viser_port}")
    try:
        stack.procs.append(
            start_proc(
                "sim",
                command(
                    "sim",
                    "--world",
                    world,
                    "--speed",
                    str(speed),
                    "--seed",
                    str(seed),
                    "--lcm-url",
                    lcm_url,
                    *sim_args,
                ),
                log_dir,
            )
        )
        serve = ["serve", "--port", str(port), "--lcm-url", lcm_url]
        serve += ["--data-dir", str(log_dir / f"data-{port}")]
        serve += ["--nodes", nodes] if nodes else ["--no-nodes"]
        serve += ["--viser-port", str(viser_port)] if viser else ["--no-viser"]
        serve += serve_args
        stack.procs.append(start_proc("server", command(*serve), log_dir))
        if publish_map:
            stack.map_publisher = MapPublisher(lcm_url, world).start()

        def up() -> bool:
            stack.check_alive()
            state = stack.api("/api/state")
            return bool(state.get("map")) and bool(state.get("pose"))

        ready_s = 40.0 if publish_map else 120.0  # a SLAM node compiles its kernels first
        wait_for(up, ready_s, f"server with a map and a pose\n{stack.logs()}", period_s=0.25)
        yield stack
    finally:
        if stack.map_publisher is not None:
            stack.map_publisher.stop()
        for p in reversed(stack.procs):
            p.stop()


FORWARD_PERIOD_S = 0.05
"""A `lockstep_station` forwards the bot's newest messages this often, wall s."""


@contextlib.contextmanager
def lockstep_station(
    lcm_url: str, log_dir: Path, *, world: str = "square", seed: int = 7
) -> Iterator[LockstepStack]:
    """The server in this process (a real uvicorn on a free port, the world map standing in for
    SLAM's), its workbench on the fake bot (no LIDAR) in lockstep: every wait of a procedure is
    one step of the bot (`server.lockstep.LockstepWaits`), so what a procedure measures does not
    depend on the machine's load. The bot's newest message of each channel is forwarded onto
    the server's bus every `FORWARD_PERIOD_S` of wall time (all of them would flood the server,
    which shares this process with a lockstep running as fast as it can); the
    server's commands to the bot come back in at the next step. The bot only moves while
    something steps it (a procedure, `advance`)."""
    import queue

    import uvicorn

    from bot.node import SimNodeConfig
    from bot.sim.fakebot import SimConfig
    from botlab.bus import Bus
    from botlab.channels import CHANNELS
    from server.app import create_app, workbench_alert
    from server.core.config import Settings
    from server.lockstep import Lockstep, LockstepWaits
    from server.procedures.bench import BenchService

    sim = Lockstep(SimNodeConfig(world=world, seed=seed, sim=SimConfig(lidar_enabled=False)), ())
    out, back = Bus(lcm_url), Bus(lcm_url)
    inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
    newest: dict[str, bytes] = {}
    lock, stop = threading.Lock(), threading.Event()

    def keep(name: str, data: bytes) -> None:
        with lock:
            newest[name] = data

    def forward() -> None:
        while not stop.wait(FORWARD_PERIOD_S):
            with lock:
                batch = list(newest.items())
                newest.clear()
            for name, data in batch:
                out.publish_bytes(name, data)

    for channel in CHANNELS:
        if channel.direction.startswith("→"):  # the server's commands, into the next step
            back.subscribe_raw(channel.name, lambda name, data: inbox.put((name, data)))
        else:
            sim.bus.subscribe_raw(channel.name, keep)
    forwarder = threading.Thread(target=forward, name="lockstep-forward", daemon=True)

    class Forwarding(LockstepWaits):
        def wait(self, cond: threading.Condition, timeout_s: float) -> None:
            while not inbox.empty():
                sim.bus.publish_bytes(*inbox.get())
            super().wait(cond, timeout_s)

    waits = Forwarding(sim)
    port = free_port()
    settings = Settings(
        lcm_url=lcm_url,
        port=port,
        nodes=[],
        viser_enabled=False,
        token=TOKEN,
        data_dir=log_dir / f"data-{port}",
    )
    app = create_app(settings)
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, name="uvicorn", daemon=True)
    back.start()
    forwarder.start()
    thread.start()
    stack = LockstepStack(lcm_url, f"http://127.0.0.1:{port}", "", sim=sim, waits=waits)
    try:
        wait_for(lambda: server.started, 30.0, "the server")
        runtime = app.state.runtime
        runtime.bench = BenchService(
            sim.bus,
            runtime.gate,
            on_failure=workbench_alert(runtime.state),
            collisions=lambda: sim.sim.bot.collisions,
            waits=waits,
        )
        runtime.bench.start()
        stack.map_publisher = MapPublisher(lcm_url, world).start()
        stack.advance(0.5)
        wait_for(lambda: stack.api("/api/state").get("pose"), 20.0, "a pose on the server")
        yield stack
    finally:
        if stack.map_publisher is not None:
            stack.map_publisher.stop()
        server.should_exit = True
        thread.join(10.0)
        stop.set()
        forwarder.join(5.0)
        back.stop()
        out.close()
        sim.close()


@dataclass
class LockstepStack(Stack):
    """A `lockstep_station`'s stack: the lockstep and its waits beside the server's URL."""

    sim: Any = None
    waits: Any = None

    def advance(self, sim_s: float) -> None:
        """Step the bot `sim_s` of sim time (the server's commands taken in on the way)."""
        end_s = self.sim.t + sim_s
        cond = threading.Condition()
        with cond:
            while self.sim.t < end_s - 1e-9:
                self.waits.wait(cond, 0.0)


def launch_browser(playwright: Any) -> Any:
    return playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)


@contextlib.contextmanager
def shared_browser() -> Iterator[Any]:
    """One chromium for a whole module (each test opens its own pages in it)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        chromium = launch_browser(pw)
        try:
            yield chromium
        finally:
            chromium.close()


@contextlib.contextmanager
def closing_contexts(chromium: Any) -> Iterator[Any]:
    """The module's chromium (`shared_browser`) for one test: every browser context the test
    opened (`browser.new_page` opens one per page) is closed after it, so no page of one test
    keeps running into the next."""
    try:
        yield chromium
    finally:
        for context in list(chromium.contexts):
            with contextlib.suppress(Exception):
                context.close()


@contextlib.contextmanager
def recording_station(lcm_url: str, logs: Path, recordings: Path) -> Iterator[Stack]:
    """`ground_station` (no 3D view) recording into `recordings`; its logs in `logs`."""
    logs.mkdir(parents=True, exist_ok=True)
    args = ("--recordings-dir", str(recordings))
    with ground_station(lcm_url, logs, viser=False, serve_args=args) as s:
        yield s


def open_dashboard(browser: Any, stack: Stack, width: int, height: int, **options: Any) -> Any:
    """A new page on the dashboard, connected and with a map; its page errors collect in
    `page.errors` (each test asserts there are none)."""
    page = browser.new_page(viewport={"width": width, "height": height}, **options)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.errors = errors
    page.goto(stack.page_url)
    page.wait_for_function("document.getElementById('conn').dataset.state === 'connected'")
    page.wait_for_function("window.botlab && botlab.frames.map.meta !== null", timeout=30000)
    return page


@contextlib.contextmanager
def dashboard_page(stack: Stack, width: int, height: int) -> Iterator[Any]:
    """A browser of its own with one dashboard page (`open_dashboard`); on exit, the page must
    have had no errors."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = launch_browser(pw)
        try:
            page = open_dashboard(browser, stack, width, height)
            yield page
            assert page.errors == [], f"page errors: {page.errors}"
        finally:
            browser.close()
