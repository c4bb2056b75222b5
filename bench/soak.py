"""Soak: the fake bot, the ground station, 20 websocket clients (5 never read), a mission every
10 s, for 10 minutes. Does the server stay fast, small and honest about what it drops?

Starts `botlab sim` (maze) and `botlab serve` (SLAM, planner, guidance supervised; its own LCM
URL, port and data directory; a known token), then:
  - 15 reading clients: the latency of each `scan` frame, from the LIDAR message's arrival at
    a plain LCM subscriber in this process (the baseline: the bus itself) to its arrival at the
    client: p50 / p95 / p99 over all reading clients;
  - 5 clients that complete the handshake and never read again (their outboxes overflow:
    the server must drop for them, not block or grow);
  - every 10 s a two-waypoint mission near the start (POST /api/missions); the answers counted
    (201, 413, 422 when the queue is full) and the missions' end states;
  - the server process's CPU (% of one core) and RSS at the start (after a warm-up) and the end:
    growth must stay within 10 %;
  - drops per reason at the end: LCM messages dropped per channel (malformed / failed), frames
    dropped per websocket client (outbox overflow), scans the reading clients missed.

Usage: .venv/bin/python bench/soak.py [--minutes 10] [--readers 15] [--idle 5] [--no-nodes]
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import psutil
import websockets

from botlab.bus import Bus
from botlab.codec import SCAN

TOKEN = "soak-token-0123456789"
REPO = Path(__file__).resolve().parents[1]
WAYPOINTS = [{"x": 0.25, "y": 0.25}, {"x": 0.25, "y": 0.75}]
"""Near the maze's start (the first corridor)."""


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def api(base: str, method: str, path: str, body: Any = None) -> tuple[int, Any]:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method=method)
    req.add_header("Authorization", f"Bearer {TOKEN}")
    if data is not None:
        req.add_header("Content-Type", "application/json")
    try:
        with urllib.request.urlopen(req, timeout=10) as resp:
            return resp.status, json.loads(resp.read() or b"null")
    except urllib.error.HTTPError as err:
        return err.code, None
    except (urllib.error.URLError, ConnectionError, TimeoutError):
        return 0, None


def never_reading(port: int) -> socket.socket:
    raw = socket.socket()
    raw.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    raw.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    raw.sendall(
        (
            f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    assert raw.recv(1024).startswith(b"HTTP/1.1 101")
    return raw


class LidarClock:
    """When each LIDAR message (by its time stamp) reached a plain LCM subscriber."""

    def __init__(self, lcm_url: str) -> None:
        self.bus = Bus(lcm_url)
        self.arrived: dict[float, float] = {}
        self.bus.subscribe(
            "LIDAR", SCAN, lambda scan: self.arrived.setdefault(round(scan.t, 6), time.monotonic())
        )
        self.bus.start()


async def reader(
    url: str, lidar: LidarClock, latencies: list[float], seen: set[float], stop: asyncio.Event
) -> None:
    async with websockets.connect(url, max_size=None, ping_interval=None) as ws:
        while not stop.is_set():
            try:
                message = await asyncio.wait_for(ws.recv(), 1.0)
            except TimeoutError:
                continue
            now = time.monotonic()
            if isinstance(message, str) and message.startswith('{"type":"scan"'):
                t = round(json.loads(message)["t"], 6)
                seen.add(t)
                sent = lidar.arrived.get(t)
                if sent is not None:
                    latencies.append(now - sent)


def sample(proc: psutil.Process, seconds: float) -> tuple[float, float]:
    """(CPU % of one core over `seconds`, RSS MB now) of the server process alone."""
    proc.cpu_percent(None)
    time.sleep(seconds)
    return proc.cpu_percent(None), proc.memory_info().rss / 1e6


def start(cmd: list[str], log: Path) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "BOTLAB_TOKEN": TOKEN}
    with log.open("wb") as out:
        return subprocess.Popen(
            cmd, cwd=REPO, stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True
        )


def stop_all(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)


async def soak(
    args: argparse.Namespace, base: str, port: int, lidar: LidarClock, server: psutil.Process
) -> dict[str, Any]:
    stop = asyncio.Event()
    latencies: list[float] = []
    seen: list[set[float]] = [set() for _ in range(args.readers)]
    url = f"ws://127.0.0.1:{port}/ws"
    tasks = [
        asyncio.create_task(reader(url, lidar, latencies, seen[i], stop))
        for i in range(args.readers)
    ]
    idle = [never_reading(port) for _ in range(args.idle)]
    await asyncio.sleep(args.warmup_s)
    latencies.clear()
    cpu0, rss0 = await asyncio.to_thread(sample, server, 2.0)
    answers: Counter[int] = Counter()
    cpu: list[float] = []
    deadline = time.monotonic() + args.minutes * 60
    while time.monotonic() < deadline:
        status, _ = await asyncio.to_thread(
            api, base, "POST", "/api/missions", {"waypoints": WAYPOINTS}
        )
        answers[status] += 1
        used, _rss = await asyncio.to_thread(
            sample, server, min(10.0, max(0.1, deadline - time.monotonic()))
        )
        cpu.append(used)
    _, rss1 = await asyncio.to_thread(sample, server, 1.0)
    _, state = await asyncio.to_thread(api, base, "GET", "/api/state")
    _, missions = await asyncio.to_thread(api, base, "GET", "/api/missions")
    stop.set()
    await asyncio.gather(*tasks, return_exceptions=True)
    for raw in idle:
        raw.close()
    missed = []
    for got in seen:  # scans on the bus while the reader was there that it never got
        if not got:
            missed.append(-1)
            continue
        arrived = lidar.arrived.copy()  # the LCM thread adds to it meanwhile
        window = {t for t in arrived if min(got) <= t <= max(got)}
        missed.append(len(window - got))
    return {
        "latencies": latencies,
        "cpu": cpu,
        "cpu_start": cpu0,
        "rss_start_mb": rss0,
        "rss_end_mb": rss1,
        "answers": dict(answers),
        "mission_states": dict(Counter(m["state"] for m in missions or [])),
        "lcm_dropped": (state or {}).get("dropped", {}),
        "ws": (state or {}).get("ws", {}),
        "scans_missed_per_reader": missed,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--readers", type=int, default=15)
    parser.add_argument("--idle", type=int, default=5)
    parser.add_argument("--warmup-s", type=float, default=20.0)
    parser.add_argument("--no-nodes", action="store_true", help="no SLAM / planner / guidance")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="soak-"))
    lcm_url = f"udpm://239.255.76.67:{free_port() % 30000 + 20000}?ttl=0"
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    nodes = ["--no-nodes"] if args.no_nodes else ["--nodes", "slam,planner,guidance"]
    cli = [sys.executable, "-m", "botlab.cli"]
    procs = [
        start([*cli, "sim", "--world", "maze", "--lcm-url", lcm_url], work / "sim.log"),
        start(
            [
                *cli,
                "serve",
                "--port",
                str(port),
                "--lcm-url",
                lcm_url,
                "--no-viser",
                "--data-dir",
                str(work / "data"),
                *nodes,
            ],
            work / "server.log",
        ),
    ]
    try:
        deadline = time.monotonic() + 60
        while api(base, "GET", "/api/state")[0] != 200:
            if time.monotonic() > deadline or procs[1].poll() is not None:
                print((work / "server.log").read_text()[-2000:])
                return 1
            time.sleep(0.5)
        lidar = LidarClock(lcm_url)
        result = asyncio.run(soak(args, base, port, lidar, psutil.Process(procs[1].pid)))
    finally:
        stop_all(procs)
    lat = np.asarray(result["latencies"]) * 1000
    p50, p95, p99 = np.percentile(lat, [50, 95, 99]) if len(lat) else (np.nan,) * 3
    growth = 100 * (result["rss_end_mb"] / result["rss_start_mb"] - 1)
    cpu = np.asarray(result["cpu"])
    print(
        f"soak: {args.minutes:g} min, {args.readers} reading + {args.idle} idle clients, "
        f"a mission every 10 s, nodes: {'none' if args.no_nodes else 'slam, planner, guidance'}"
    )
    print(
        f"scan frame latency (LCM arrival -> reading client), {len(lat)} frames: "
        f"p50 {p50:.1f} ms, p95 {p95:.1f} ms, p99 {p99:.1f} ms"
    )
    print(
        f"server CPU: median {np.median(cpu):.1f} %, max {cpu.max():.1f} % of one core "
        f"(start {result['cpu_start']:.1f} %)"
    )
    print(
        f"server RSS: {result['rss_start_mb']:.1f} MB at the start, "
        f"{result['rss_end_mb']:.1f} MB at the end ({growth:+.1f} %; target <= +10 %)"
    )
    print(f"POST /api/missions answers: {result['answers']}")
    print(f"mission states: {result['mission_states']}")
    dropped_per_client = [c.get("dropped") for c in result["ws"].get("per_client", [])]
    print(f"drops: LCM per channel {result['lcm_dropped'] or 'none'}")
    print(
        f"drops: websocket frames {result['ws'].get('dropped')} in all, "
        f"per client {dropped_per_client}"
    )
    print(f"drops: scans missed per reading client {result['scans_missed_per_reader']}")
    print(f"logs: {work}")
    return 0 if growth <= 10.0 else 3


if __name__ == "__main__":
    raise SystemExit(main())
