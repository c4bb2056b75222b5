"""Websocket latency: a LIDAR message on LCM to its `scan` frame at websocket clients.

Starts `botlab serve` (no nodes, no 3D view) as a subprocess on its own LCM URL and a free port,
plays a bot on LCM (LIDAR 8 Hz with 360 beams, an 800 x 800 SLAM_MAP at 1 Hz of which a
240 x 240 patch changes each time, odometry / truth / wheel telemetry at 50 Hz, SLAM pose 8 Hz)
and measures, with 1 and
then 10 clients:
  - latency from the LIDAR `utime` (stamped with the wall clock just before publishing) to the
    arrival of its `scan` frame at each client: p50 / p95 / p99;
  - the baseline in the same run: LIDAR publish to delivery at a plain LCM subscriber;
  - the server process's CPU share (psutil, % of one core) over the window.
Targets (issue 3): p95 <= 30 ms with 10 clients; server <= 25 % of one core.

Usage: .venv/bin/python bench/ws_latency.py [--seconds 10] [--clients 1 10]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import socket
import struct
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import psutil
import websockets

from botlab.bus import Bus
from botlab.cli import command
from botlab.codec import pose_to_lcm, s_to_us, scan_to_lcm
from botlab.types import LidarScan, Pose2D
from lcmtypes import lidar_t, occupancy_grid_t, wheel_telemetry_t


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def percentiles(values: list[float]) -> tuple[float, float, float]:
    if not values:
        return (float("nan"),) * 3  # type: ignore[return-value]
    p50, p95, p99 = np.percentile(np.asarray(values) * 1000.0, [50, 95, 99])
    return float(p50), float(p95), float(p99)


def grid_bytes(cells: np.ndarray, ox: float, oy: float, cell: float, t: float) -> bytes:
    """occupancy_grid_t bytes built with numpy (lcm-gen's encoder takes ~100 ms of this
    process's GIL for 800 x 800 cells, which would delay the clients measured here)."""
    h, w = cells.shape
    head = struct.pack(">qfffiii", s_to_us(t), ox, oy, cell, w, h, h * w)
    return occupancy_grid_t._get_packed_fingerprint() + head + cells.astype(np.int8).tobytes()


class FakeBot:
    """Publishes the bench load on LCM from a thread."""

    def __init__(self, url: str, map_cells: int) -> None:
        self.bus = Bus(url)
        self.stop = threading.Event()
        self.n = map_cells
        self.cells = np.zeros((map_cells, map_cells), dtype=np.int8)
        self.cells[::40, :] = 120
        self.rng = random.Random(0)

    def run(self) -> None:
        n = 360
        thetas = np.linspace(2 * np.pi / n, 2 * np.pi, n)
        ranges = 1.0 + np.abs(np.sin(thetas * 3))
        start = time.monotonic()
        tick = 0
        while not self.stop.is_set():
            tick += 1
            target = start + tick * 0.02  # 50 Hz base clock
            delay = target - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            t = time.time()
            x = 0.001 * tick
            self.bus.publish("MBOT_ODOMETRY", pose_to_lcm(Pose2D(x, 0.0, 0.0, t)))
            self.bus.publish("TRUE_POSE", pose_to_lcm(Pose2D(x, 0.01, 0.0, t)))
            wheels = wheel_telemetry_t()
            wheels.utime = s_to_us(t)
            wheels.setpoint_m_s = [0.2, 0.2]
            wheels.measured_m_s = [0.19, 0.21]
            wheels.command = [0.3, 0.31]
            wheels.integrator = [0.0, 0.0]
            self.bus.publish("WHEEL_TELEMETRY", wheels)
            if tick % 6 == 0:  # 8.3 Hz
                self.bus.publish("SLAM_POSE", pose_to_lcm(Pose2D(x, 0.0, 0.0, t)))
                msg = scan_to_lcm(LidarScan(0.0, ranges, thetas, np.zeros(n), np.zeros(n)))
                msg.utime = s_to_us(time.time())  # the send time, read by the clients
                self.bus.publish("LIDAR", msg)
            if tick % 50 == 0:  # 1 Hz: a scan's worth of cells (3 m around a point) changes
                r0, c0 = self.rng.randrange(self.n), self.rng.randrange(self.n)
                patch = self.cells[max(0, r0 - 120) : r0 + 120, max(0, c0 - 120) : c0 + 120]
                patch[...] = np.clip(patch.astype(np.int16) - 5, -127, 127).astype(np.int8)
                self.bus.publish_bytes("SLAM_MAP", grid_bytes(self.cells, -10.0, -10.0, 0.025, t))


class Baseline:
    """A plain LCM subscriber: LIDAR publish-to-delivery latency."""

    def __init__(self, url: str) -> None:
        self.bus = Bus(url)
        self.latencies: list[float] = []
        self.recording = False
        self.bus.subscribe("LIDAR", lidar_t, self._on)

    def _on(self, msg: lidar_t) -> None:
        if self.recording:
            self.latencies.append(time.time() - msg.utime / 1e6)


async def client(url: str, latencies: list[float], ready: asyncio.Event, end: float) -> None:
    async with websockets.connect(url, max_size=None) as ws:
        ready.set()
        while time.monotonic() < end:
            try:
                message = await asyncio.wait_for(
                    ws.recv(), timeout=max(0.01, end - time.monotonic())
                )
            except TimeoutError:
                break
            now = time.time()
            if isinstance(message, str) and message.startswith('{"type":"scan"'):
                latencies.append(now - json.loads(message)["t"])


async def measure(
    url: str, n_clients: int, seconds: float, server: psutil.Process, base: Baseline
) -> dict[str, object]:
    warmup_s = 1.5
    end = time.monotonic() + warmup_s + seconds
    per_client: list[list[float]] = [[] for _ in range(n_clients)]
    events = [asyncio.Event() for _ in range(n_clients)]
    tasks = [
        asyncio.create_task(client(url, per_client[i], events[i], end)) for i in range(n_clients)
    ]
    await asyncio.wait_for(asyncio.gather(*(e.wait() for e in events)), 30.0)
    await asyncio.sleep(warmup_s)
    for lat in per_client:
        lat.clear()
    base.latencies.clear()
    base.recording = True
    cpu0, wall0 = server.cpu_times(), time.monotonic()
    await asyncio.gather(*tasks)
    cpu1, wall1 = server.cpu_times(), time.monotonic()
    base.recording = False
    cpu_s = (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system)
    all_lat = [v for lat in per_client for v in lat]
    return {
        "clients": n_clients,
        "frames": len(all_lat),
        "ws": percentiles(all_lat),
        "lcm": percentiles(list(base.latencies)),
        "cpu_pct": 100.0 * cpu_s / (wall1 - wall0),
    }


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=10.0, help="measurement window per run")
    parser.add_argument("--clients", type=int, nargs="+", default=[1, 10])
    parser.add_argument("--map-cells", type=int, default=800, help="map side, cells (800: 20 m)")
    args = parser.parse_args()

    port = free_port()
    lcm_url = f"udpm://239.255.76.67:{random.randrange(20000, 60000)}?ttl=0"
    cmd = command(
        "--log-level",
        "WARNING",
        "serve",
        "--port",
        str(port),
        "--lcm-url",
        lcm_url,
        "--no-nodes",
        "--no-viser",
    )
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        cwd=Path(__file__).resolve().parents[1],
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    bot = FakeBot(lcm_url, args.map_cells)
    base = Baseline(lcm_url)
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/api/state", timeout=1).read()
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    sys.stderr.write(proc.stderr.read().decode() if proc.stderr else "")
                    raise SystemExit("server did not start") from None
                time.sleep(0.2)
        base.bus.start()
        threading.Thread(target=bot.run, daemon=True).start()
        server = psutil.Process(proc.pid)
        ws_url = f"ws://127.0.0.1:{port}/ws"
        print(f"server pid {proc.pid} on {ws_url}, LCM {lcm_url}; {args.seconds:g} s per run")
        print(
            f"load: LIDAR 8.3 Hz (360 beams), SLAM_MAP 1 Hz ({args.map_cells}^2 cells, a 240^2"
            " patch changing), odometry / truth / wheel telemetry 50 Hz"
        )
        print()
        print(
            f"{'clients':>7} {'frames':>7} | {'ws p50':>7} {'p95':>7} {'p99':>7} ms | "
            f"{'LCM p50':>7} {'p95':>7} ms | {'p50 ratio':>9} | {'server CPU':>10}"
        )
        results = []
        for n in args.clients:
            r = asyncio.run(measure(ws_url, n, args.seconds, server, base))
            results.append(r)
            ws, lcm = r["ws"], r["lcm"]  # type: ignore[misc]
            ratio = ws[0] / lcm[0] if lcm[0] > 0 else float("nan")  # type: ignore[index]
            print(
                f"{n:>7} {r['frames']:>7} | {ws[0]:7.2f} {ws[1]:7.2f} {ws[2]:7.2f}    | "  # type: ignore[index]
                f"{lcm[0]:7.3f} {lcm[1]:7.3f}    | {ratio:9.1f} | {r['cpu_pct']:9.1f}%"
            )
        print()
        worst = results[-1]
        p95 = worst["ws"][1]  # type: ignore[index]
        cpu = max(float(r["cpu_pct"]) for r in results)  # type: ignore[arg-type]
        print(
            f"target p95 <= 30 ms with {worst['clients']} clients: {p95:.2f} ms -> "
            f"{'OK' if p95 <= 30 else 'MISSED'}"
        )
        print(
            f"target server <= 25 % of one core: {cpu:.1f} % -> {'OK' if cpu <= 25 else 'MISSED'}"
        )
    finally:
        bot.stop.set()
        base.bus.stop()
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
