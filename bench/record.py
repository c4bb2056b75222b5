"""Recording overhead and replay timing.

1. Recording: `botlab sim` (the fake bot, speed 1 by default: the sim's own rates, about 420
   messages/s with LIDAR 8 Hz) on its own LCM URL, with `botlab record` and, as the baseline
   in the same run, a process that subscribes to every channel and only counts. Prints each
   one's CPU share (% of one core, psutil) over the window, and the messages the recorder
   missed: gaps in the 50 Hz MBOT_ODOMETRY / TRUE_POSE time stamps and in the LIDAR
   revolutions, plus what its write queue dropped.
2. Replay: the recorded log played back at 1x by `botlab.recording.player` and, as the
   baseline, by LCM's `lcm-logplayer`, each onto its own URL; one subscriber measures each
   message's lateness (arrival minus the log's timing, both aligned at the first message):
   p50 / p95 / p99, and the player's own publish lateness.
3. The ground station records (`POST /api/recordings`): `botlab serve --no-nodes` beside the
   sim; the server's CPU share over a window before, while and after recording (the overhead
   is the middle one minus the mean of the others, all in the same run), the messages missing
   from its log (time-stamp gaps, as in 1) and what its recorder dropped. Then the recording
   is opened for replay in the server and seeked to random times: the round trip of each
   seek (`PATCH /api/replay`, which builds that moment's state), next to a plain
   `GET /api/replay` round trip as the baseline.

Usage: .venv/bin/python bench/record.py [--seconds 20] [--speed 1] [--seeks 20]
"""

from __future__ import annotations

import argparse
import json
import random
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import psutil

from bot.cli import sim_command
from botlab.bus import Bus
from botlab.cli import command
from botlab.recording.eventlog import EventLogReader
from botlab.recording.pacing import COMMAND_CHANNELS
from lcmtypes import lidar_t, pose2D_t

ROOT = Path(__file__).resolve().parents[1]
COUNTER = """
import sys, time
from botlab.bus import Bus
bus = Bus(sys.argv[1]); count = [0]
bus.subscribe_raw(".*", lambda c, d: count.__setitem__(0, count[0] + 1), queue_capacity=20000)
bus.start(); time.sleep(float(sys.argv[2])); print(count[0])
"""


def url(port: int) -> str:
    return f"udpm://239.255.76.67:{port}?ttl=0"


def cpu_share(process: psutil.Process, seconds: float) -> float:
    """% of one core used by `process` over the next `seconds`."""
    start = process.cpu_times()
    time.sleep(seconds)
    end = process.cpu_times()
    return 100.0 * ((end.user - start.user) + (end.system - start.system)) / seconds


def gaps(path: Path) -> dict[str, int]:
    """Messages missing from the log: gaps in the 50 Hz pose stamps and in LIDAR revolutions."""
    stamps: dict[str, list[int]] = {"MBOT_ODOMETRY": [], "TRUE_POSE": [], "LIDAR": []}
    with EventLogReader(path) as reader:
        for event in reader.events():
            if event.channel in ("MBOT_ODOMETRY", "TRUE_POSE"):
                stamps[event.channel].append(pose2D_t.decode(event.data).utime)
            elif event.channel == "LIDAR":
                stamps["LIDAR"].append(lidar_t.decode(event.data).utime)
    missing = {}
    for channel, times in stamps.items():
        steps = np.diff(np.asarray(times, dtype=np.int64))
        if steps.size == 0:
            missing[channel] = -1
            continue
        period = float(np.median(steps))
        missing[channel] = int(np.sum(np.rint(steps / period) - 1))
    return missing


def record(seconds: float, speed: float, log_path: Path) -> None:
    sim_url, base = url(7801), [sys.executable]
    sim = subprocess.Popen(
        sim_command(world="maze", speed=speed, seed=0, lcm_url=sim_url),
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    time.sleep(3.0)  # the sim loads its world and warms up its ray caster
    counter = subprocess.Popen(
        [*base, "-c", COUNTER, sim_url, str(seconds + 2.0)], cwd=ROOT, stdout=subprocess.PIPE
    )
    recorder = subprocess.Popen(
        command(
            "--log-level",
            "WARNING",
            "record",
            str(log_path),
            "--lcm-url",
            sim_url,
            "--duration",
            str(seconds + 2.0),
        ),
        cwd=ROOT,
        stdout=subprocess.PIPE,
    )
    time.sleep(1.0)
    shares: dict[str, float] = {}

    def measure(name: str, pid: int) -> None:
        shares[name] = cpu_share(psutil.Process(pid), seconds)

    threads = [
        threading.Thread(target=measure, args=("recorder", recorder.pid)),
        threading.Thread(target=measure, args=("counter", counter.pid)),
        threading.Thread(target=measure, args=("sim", sim.pid)),
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    summary = recorder.communicate(timeout=30)[0].decode().strip()
    counted = int(counter.communicate(timeout=30)[0].decode().strip() or 0)
    sim.terminate()
    sim.wait(timeout=10)
    missing = gaps(log_path)
    print(f"recording, sim at {speed}x, {seconds:.0f} s window:")
    print(
        f"  botlab record CPU {shares['recorder']:.1f} % of a core; "
        f"baseline (subscribe and count only) {shares['counter']:.1f} %; "
        f"sim {shares['sim']:.1f} %"
    )
    print(f"  {summary}")
    print(f"  baseline subscriber counted {counted} messages")
    print(f"  missing from the log (time-stamp gaps): {missing}")


def arrivals_of(play: object, target_url: str, expected: int) -> list[float]:
    bus = Bus(target_url)
    arrivals: list[float] = []
    bus.subscribe_raw(
        ".*",
        lambda c, _d: None if c in COMMAND_CHANNELS else arrivals.append(time.monotonic()),
        queue_capacity=20000,
    )
    bus.start()
    time.sleep(0.2)
    play()  # type: ignore[operator]
    time.sleep(0.5)
    bus.stop()
    if len(arrivals) != expected:
        print(f"  (received {len(arrivals)} of {expected} messages)")
    return arrivals


def lateness_ms(arrivals: list[float], stamps_us: list[int]) -> tuple[float, float, float]:
    """Arrival minus the log's timing, with the schedule anchored so the earliest message is
    on time (anchoring at the first message would make everything early if it was late)."""
    n = min(len(arrivals), len(stamps_us))
    offsets = np.asarray(arrivals[:n]) - np.asarray(stamps_us[:n], dtype=np.float64) / 1e6
    late = (offsets - offsets.min()) * 1000.0
    p50, p95, p99 = np.percentile(late, [50, 95, 99])
    return float(p50), float(p95), float(p99)


def replay(log_path: Path) -> None:
    with EventLogReader(log_path) as reader:
        headers = sorted(reader.headers(), key=lambda h: h.timestamp_us)
    stamps = [h.timestamp_us for h in headers if h.channel not in COMMAND_CHANNELS]
    ours_url, theirs_url = url(7802), url(7803)
    summary: list[str] = []

    def run_ours() -> None:
        out = subprocess.run(
            command("replay", str(log_path), "--lcm-url", ours_url),
            cwd=ROOT,
            check=True,
            capture_output=True,
            text=True,
        )
        summary.append(out.stdout.strip().splitlines()[-1])

    def run_logplayer() -> None:
        logplayer = Path(sys.executable).with_name("lcm-logplayer")
        subprocess.run(
            [str(logplayer), f"--lcm-url={theirs_url}", str(log_path)],
            check=True,
            capture_output=True,
        )

    ours = arrivals_of(run_ours, ours_url, len(stamps))
    theirs = arrivals_of(run_logplayer, theirs_url, len(stamps))
    print(f"replay at 1x, {len(stamps)} messages, lateness at a subscriber p50 / p95 / p99:")
    print("  botlab replay  {:.2f} / {:.2f} / {:.2f} ms".format(*lateness_ms(ours, stamps)))
    print(
        "  lcm-logplayer  {:.2f} / {:.2f} / {:.2f} ms (baseline)".format(
            *lateness_ms(theirs, stamps)
        )
    )
    print(f"  botlab replay says: {summary[0] if summary else '?'}")


def http(base: str, path: str, method: str = "GET", body: Any = None) -> Any:
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(base + path, data=data, method=method)
    request.add_header("Content-Type", "application/json")
    with urllib.request.urlopen(request, timeout=60) as response:
        return json.loads(response.read().decode() or "null")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def wait_up(base: str, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            http(base, "/api/state")
            return
        except OSError:
            time.sleep(0.3)
    raise RuntimeError("the server did not come up")


def round_trips_ms(call: Any, count: int) -> tuple[float, float]:
    """Median and p95 of `count` calls of `call()`, ms."""
    times = []
    for _ in range(count):
        start = time.perf_counter()
        call()
        times.append((time.perf_counter() - start) * 1000.0)
    p50, p95 = np.percentile(times, [50, 95])
    return float(p50), float(p95)


def server_recording(seconds: float, speed: float, folder: Path, seeks: int) -> None:
    sim_url, port = url(7804), free_port()
    base = f"http://127.0.0.1:{port}"
    quiet = {"cwd": ROOT, "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    sim = subprocess.Popen(sim_command(world="maze", speed=speed, seed=0, lcm_url=sim_url), **quiet)
    serve = ["--log-level", "WARNING", "serve", "--no-nodes", "--no-viser", "--port", str(port)]
    serve += ["--lcm-url", sim_url, "--recordings-dir", str(folder)]
    server = subprocess.Popen(command(*serve), **quiet)  # type: ignore[call-overload]
    try:
        wait_up(base)
        time.sleep(2.0)
        process = psutil.Process(server.pid)
        before = cpu_share(process, seconds)
        started = http(base, "/api/recordings", "POST", {"action": "start", "name": "srv"})
        during = cpu_share(process, seconds)
        stopped = http(base, "/api/recordings", "POST", {"action": "stop"})
        after = cpu_share(process, seconds)
        missing = gaps(folder / started["name"])
        overhead = during - (before + after) / 2
        print(f"server recording, sim at {speed}x, {seconds:.0f} s windows:")
        print(
            f"  botlab serve CPU {before:.1f} % before, {during:.1f} % recording, {after:.1f} % "
            f"after: recording costs {overhead:.1f} % of a core"
        )
        count = sum(stopped["messages"].values())
        print(
            f"  recorded {count} messages in {stopped['duration_s']:.1f} s, "
            f"{stopped['size_bytes'] / 1e6:.1f} MB; recorder dropped {stopped['dropped']}"
        )
        print(f"  missing from the log (time-stamp gaps): {missing}")
        sim.terminate()
        sim.wait(timeout=10)
        opened = http(base, "/api/replay", "POST", {"name": started["name"]})
        rng = random.Random(0)
        duration = opened["duration_s"]
        seek_p50, seek_p95 = round_trips_ms(
            lambda: http(base, "/api/replay", "PATCH", {"t_s": rng.uniform(0, duration)}), seeks
        )
        get_p50, get_p95 = round_trips_ms(lambda: http(base, "/api/replay"), seeks)
        print(
            f"  replay in the server, {seeks} seeks to random times of the {duration:.0f} s "
            f"log: {seek_p50:.1f} / {seek_p95:.1f} ms p50 / p95; baseline GET /api/replay "
            f"{get_p50:.1f} / {get_p95:.1f} ms"
        )
    finally:
        for child in (server, sim):
            child.terminate()
            child.wait(timeout=15)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="recording window, s")
    parser.add_argument("--speed", type=float, default=1.0, help="sim speed factor")
    parser.add_argument("--seeks", type=int, default=20, help="seeks timed in the server")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-record-") as folder:
        log_path = Path(folder) / "bench.lcm"
        record(args.seconds, args.speed, log_path)
        replay(log_path)
        server_recording(args.seconds, args.speed, Path(folder) / "server", args.seeks)


if __name__ == "__main__":
    main()
