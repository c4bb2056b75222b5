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

Usage: .venv/bin/python bench/record.py [--seconds 20] [--speed 1]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="recording window, s")
    parser.add_argument("--speed", type=float, default=1.0, help="sim speed factor")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-record-") as folder:
        log_path = Path(folder) / "bench.lcm"
        record(args.seconds, args.speed, log_path)
        replay(log_path)


if __name__ == "__main__":
    main()
