"""kill -9 of `botlab demo` during an exploration, then `botlab demo --resume`: what comes back.

Starts `botlab demo` on a data folder of its own, starts an exploration, lets it map for
`--explore-s`, notes the map's known cells and the missions, kills the server with SIGKILL (its
nodes die with it: the lifeline), starts `botlab demo --resume` on the same folder and prints:
the missions the old run had and how they came back (`interrupted`), the known cells after the
resume against before (SLAM's checkpoint), the seconds from the new start to the API answering
and to the map being back (>= 90 % of the cells), and how many of the old process group were
still alive 10 s after the kill. The baseline is the same run's own figures before the kill.

Usage: nice -n 10 .venv/bin/python bench/resume.py [--explore-s 40]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

import psutil

TOKEN = "bench-resume-token"


def call(base: str, method: str, path: str, body: object = None) -> Any:
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(
        base + path,
        data=data,
        method=method,
        headers={"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"},
    )
    try:
        with urllib.request.urlopen(request, timeout=5) as answer:
            return json.loads(answer.read() or b"null")
    except (OSError, ValueError):
        return None


def known_cells(base: str) -> int:
    meta = call(base, "GET", "/api/map")
    if not isinstance(meta, dict):
        return 0
    return round(meta["known_fraction"] * meta["width"] * meta["height"])


def start(data: Path, port: int, viser: int, *extra: str) -> subprocess.Popen[bytes]:
    argv = [sys.executable, "-m", "botlab.cli", "demo", "--data-dir", str(data)]
    argv += ["--port", str(port), "--viser-port", str(viser), "--lcm-url"]
    argv += [f"udpm://239.255.76.67:{port + 1}?ttl=0", *extra]
    env = {**os.environ, "BOTLAB_TOKEN": TOKEN}
    return subprocess.Popen(
        argv,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def wait(predicate: Any, timeout_s: float) -> float | None:
    """Seconds until `predicate()` was true, None if it never was."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if predicate():
            return time.monotonic() - t0
        time.sleep(0.25)
    return None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--explore-s", type=float, default=40.0)
    parser.add_argument("--port", type=int, default=8310)
    args = parser.parse_args()
    base = f"http://127.0.0.1:{args.port}"
    data = Path(tempfile.mkdtemp(prefix="botlab-resume-"))
    first = start(data, args.port, args.port + 2)
    try:
        up_s = wait(lambda: call(base, "GET", "/api/state") is not None, 120)
        wait(lambda: known_cells(base) > 0, 120)
        mission = call(base, "POST", "/api/missions", {"kind": "explore"})
        time.sleep(args.explore_s)
        before = known_cells(base)
        missions_before = call(base, "GET", "/api/missions") or []
    finally:
        group = [p.pid for p in psutil.Process(first.pid).children(recursive=True)]
        first.send_signal(signal.SIGKILL)  # the server alone: its nodes must follow
        first.wait(10)
    time.sleep(10)
    alive = [
        pid for pid in group if psutil.pid_exists(pid) and psutil.Process(pid).status() != "zombie"
    ]
    for pid in alive:
        os.kill(pid, signal.SIGKILL)
    t0 = time.monotonic()
    second = start(data, args.port, args.port + 2, "--resume")
    try:
        back_s = wait(lambda: call(base, "GET", "/api/state") is not None, 120)
        map_s = wait(lambda: known_cells(base) >= 0.9 * before, 120)
        after = known_cells(base)
        listed = {m["id"]: m["state"] for m in call(base, "GET", "/api/missions") or []}
        total_s = time.monotonic() - t0
    finally:
        os.killpg(second.pid, signal.SIGTERM)
        second.wait(30)
    old = [m["id"] for m in missions_before]
    print(f"first start: API up in {up_s} s; explored {args.explore_s:g} s")
    print(f"missions before the kill: {len(old)} ({[m['state'] for m in missions_before]})")
    kept = [listed.get(i) for i in old]
    print(f"after --resume: {sum(s is not None for s in kept)} of {len(old)} listed, as {kept}")
    print(f"known cells: {before} before, {after} after ({100.0 * after / max(1, before):.0f} %)")
    print(f"seconds from the new start: API {back_s}, map >= 90 % {map_s} (total {total_s:.1f})")
    print(f"old processes alive 10 s after kill -9 of the server: {len(alive)} of {len(group)}")
    print(f"mission started: {bool(mission)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
