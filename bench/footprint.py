"""Footprint of `botlab demo`: RSS and CPU per process, idle and while crossing the maze.

Starts `botlab demo` (fake bot in the maze, SLAM, planner, guidance, explorer, the ground
station) on a private LCM URL and free ports, lets it settle, then measures every process of the
stack for `--idle-s` seconds with the robot standing still and no browser open, then sends a goal
across the maze (PATH_REQUEST, as the dashboard does) and measures again until guidance reports
REACHED (or `--drive-s` passes). RSS is resident memory (shared libraries count once per
process, as `ps` shows it); PSS shares them out fairly; CPU is % of one core over the window.

With `--baseline REF` the same measurement is made first on the git revision REF (checked out
into a temporary worktree and run with this interpreter), so "before" and "after" come from the
same machine in the same run. Medians over `--runs`.

Each tree is first run once unmeasured (`--no-warm-up` skips it): a baseline checked out into a
fresh worktree has no numba cache yet, and its kernels would be compiled while it is measured.
A baseline that has SLAM's ahead-of-time kernels (`server/slam/aot.py`) gets them built first,
as `make venv` builds them in a checkout, so that its SLAM does not load numba's JIT instead.

With `--container` the same stack is also measured as docker/compose.yaml runs it (the image
built and started as `make container-check` does it, docker/check.py: the bot and the server
containers on the host network, a private bus, free ports), after `botlab demo` outside
containers in the same run. The processes measured are those of the two containers (seen from
the host, which shares their kernel) and the engine's monitor of each (podman's conmon,
Docker's containerd shim), which counts to the container it watches; the first start of the
stack is the warm-up (it fills the numba cache volume, as the first `botlab demo` fills the
checkout's).

Usage: `python bench/footprint.py [--baseline bee41ae] [--container] [--runs 1] [--idle-s 10]`.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import psutil

from botlab.bus import Bus
from botlab.channels import GUIDANCE_STATUS, PATH_REQUEST, SLAM_MAP
from botlab.cli import command
from lcmtypes import guidance_status_t, planner_request_t

ROOT = Path(__file__).resolve().parents[1]
GOAL_XY = (4.725, 4.725)
"""Across the maze, as bench/maze.py: from the start cell to the top-right cell."""
ROLES = ("server", "sim", "slam", "planner", "guidance", "explorer")
Labeller = Callable[[psutil.Process], str]
ENGINE_MONITORS = ("conmon", "containerd-shim")
"""The container engine's process beside each container (it counts to the container)."""


@dataclass(frozen=True)
class Sample:
    """One process over one window."""

    role: str
    rss_mb: float
    pss_mb: float
    cpu_pct: float


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def role_of(cmdline: list[str]) -> str:
    """Which part of the stack a process is, from its `botlab ...` command line."""
    if cmdline and Path(cmdline[0]).name.startswith(ENGINE_MONITORS):
        return "engine"
    args = cmdline[cmdline.index("botlab.cli") + 1 :] if "botlab.cli" in cmdline else cmdline
    if "node" in args:
        names = args[args.index("node") + 1 :]
        return "+".join(n for n in names if not n.startswith("-") and n in ROLES[2:]) or "node"
    if "sim" in args:
        return "sim"
    return "server"


def pss_mb(proc: psutil.Process) -> float:
    try:
        text = Path(f"/proc/{proc.pid}/smaps_rollup").read_text()
    except OSError:
        return float("nan")
    for line in text.splitlines():
        if line.startswith("Pss:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def stack_processes(root: psutil.Process) -> list[psutil.Process]:
    return [root, *root.children(recursive=True)]


def label_of(proc: psutil.Process) -> str:
    return role_of(proc.cmdline())


def measure(
    procs: list[psutil.Process], window_s: float, label: Labeller = label_of
) -> list[Sample]:
    """CPU over `window_s` and memory at its end, per process of the stack."""
    start = {}
    for p in procs:
        with contextlib.suppress(psutil.Error):
            t = p.cpu_times()
            start[p.pid] = t.user + t.system
    t0 = time.monotonic()
    time.sleep(window_s)
    wall = time.monotonic() - t0
    samples = []
    for p in procs:
        with contextlib.suppress(psutil.Error):
            t = p.cpu_times()
            cpu = 100.0 * (t.user + t.system - start.get(p.pid, t.user + t.system)) / wall
            role = label(p)
            samples.append(Sample(role, p.memory_info().rss / 2**20, pss_mb(p), cpu))
    return samples


def wait_for_map(bus: Bus, timeout_s: float) -> bool:
    seen: list[bytes] = []
    bus.subscribe_raw(SLAM_MAP, lambda _c, data: seen.append(data))
    deadline = time.monotonic() + timeout_s
    while not seen and time.monotonic() < deadline:
        bus.handle(0.1)
    return bool(seen)


def drive_across(
    procs: list[psutil.Process], bus: Bus, budget_s: float, label: Labeller = label_of
) -> tuple[list[Sample], str]:
    """Send the goal, measure until REACHED (or FAILED, or the budget runs out)."""
    states: list[int] = []
    bus.subscribe_raw(
        GUIDANCE_STATUS, lambda _c, data: states.append(guidance_status_t.decode(data).state)
    )
    request = planner_request_t()
    request.utime = int(time.time() * 1e6)
    request.goal.x, request.goal.y = GOAL_XY
    request.goal.utime = request.utime
    request.require_plan = True
    bus.publish(PATH_REQUEST, request)
    start = {p.pid: sum(p.cpu_times()[:2]) for p in procs}
    t0 = time.monotonic()
    peak: dict[int, float] = {}
    outcome = "timeout"
    while time.monotonic() - t0 < budget_s:
        bus.handle(0.2)
        for p in procs:
            with contextlib.suppress(psutil.Error):
                peak[p.pid] = max(peak.get(p.pid, 0.0), p.memory_info().rss / 2**20)
        if states and states[-1] in (guidance_status_t.REACHED, guidance_status_t.FAILED):
            outcome = "reached" if states[-1] == guidance_status_t.REACHED else "failed"
            break
    wall = time.monotonic() - t0
    samples = []
    for p in procs:
        with contextlib.suppress(psutil.Error):
            cpu = 100.0 * (sum(p.cpu_times()[:2]) - start.get(p.pid, 0.0)) / wall
            samples.append(Sample(label(p), peak.get(p.pid, 0.0), pss_mb(p), cpu))
    return samples, f"{outcome} in {wall:.0f} s"


def run_stack(
    tree: Path, args: argparse.Namespace, *, measured: bool = True
) -> tuple[list[Sample], list[Sample], str]:
    """One demo run on the source tree `tree`: (idle samples, driving samples, outcome).

    Unmeasured (`measured=False`), it only waits for the first map and `--warm-up-s`: a
    warm-up that fills numba's cache of a fresh tree (`make venv` does it for SLAM), so that
    no kernel is compiled while a tree is measured."""
    port = 20000 + free_port() % 40000
    url = f"udpm://239.255.76.67:{port}?ttl=0"
    cmd = command("--log-level", "WARNING", "demo")
    cmd += ["--lcm-url", url, "--port", str(free_port()), "--viser-port", str(free_port())]
    env = {**os.environ, "PYTHONPATH": str(tree)}
    with tempfile.TemporaryFile() as log:
        popen = subprocess.Popen(
            cmd, cwd=tree, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
        root = psutil.Process(popen.pid)
        bus = Bus(url)
        try:
            if not wait_for_map(bus, 90.0):
                log.seek(0)
                raise RuntimeError(f"no SLAM_MAP from the demo:\n{log.read().decode()[-3000:]}")
            time.sleep(args.settle_s if measured else args.warm_up_s)
            if not measured:
                return [], [], "warm-up"
            idle = measure(stack_processes(root), args.idle_s)
            driving, outcome = drive_across(stack_processes(root), bus, args.drive_s)
        finally:
            bus.stop()
            with contextlib.suppress(ProcessLookupError):
                os.killpg(popen.pid, signal.SIGTERM)
            try:
                popen.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(popen.pid, signal.SIGKILL)
    return idle, driving, outcome


def load_container_check() -> ModuleType:
    """docker/check.py (engine, base, build, compose), which is a script, not a package."""
    spec = importlib.util.spec_from_file_location("container_check", ROOT / "docker" / "check.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def container_processes(check: ModuleType, stack: object, service: str) -> list[psutil.Process]:
    """The processes of one service's container and the engine's monitor of it."""
    engine = stack.engine  # type: ignore[attr-defined]
    name = stack.container(service)  # type: ignore[attr-defined]
    pid = int(engine("inspect", "--format", "{{.State.Pid}}", name, capture=True).stdout)
    root = psutil.Process(pid)
    parent = root.parent()
    monitor = [parent] if parent and parent.name().startswith(ENGINE_MONITORS) else []
    return [*monitor, *stack_processes(root)]


def run_container_stack(
    check: ModuleType, engine: object, args: argparse.Namespace, *, measured: bool = True
) -> tuple[list[Sample], list[Sample], str]:
    """One start of docker/compose.yaml (the image built already): as `run_stack`."""
    project = f"botlab-footprint-{os.getpid()}"
    with check.stack_up(engine, check.IMAGE, project) as stack:
        bus = Bus(stack.env["BOTLAB_LCM_URL"])
        try:
            if not wait_for_map(bus, 180.0):
                raise RuntimeError(f"no SLAM_MAP from the container stack {project}")
            time.sleep(args.settle_s if measured else args.warm_up_s)
            if not measured:
                return [], [], "warm-up"
            server = container_processes(check, stack, "server")
            bot = container_processes(check, stack, "bot")
            bot_pids = {p.pid for p in bot}

            def label(proc: psutil.Process) -> str:
                return "sim" if proc.pid in bot_pids else label_of(proc)

            idle = measure(server + bot, args.idle_s, label)
            driving, outcome = drive_across(server + bot, bus, args.drive_s, label)
        finally:
            bus.stop()
    return idle, driving, outcome


def by_role(runs: list[list[Sample]]) -> dict[str, Sample]:
    """Median per role over runs (roles summed within a run first)."""
    per_role: dict[str, list[Sample]] = {}
    for samples in runs:
        summed: dict[str, Sample] = {}
        for s in samples:
            old = summed.get(s.role)
            summed[s.role] = (
                s
                if old is None
                else Sample(
                    s.role, old.rss_mb + s.rss_mb, old.pss_mb + s.pss_mb, old.cpu_pct + s.cpu_pct
                )
            )
        for role, s in summed.items():
            per_role.setdefault(role, []).append(s)
    return {
        role: Sample(
            role,
            statistics.median(s.rss_mb for s in ss),
            statistics.median(s.pss_mb for s in ss),
            statistics.median(s.cpu_pct for s in ss),
        )
        for role, ss in per_role.items()
    }


def report(title: str, table: dict[str, Sample]) -> None:
    print(f"  {title}")
    print(f"    {'process':<24} {'RSS MB':>8} {'PSS MB':>8} {'CPU %':>7}")
    for role in sorted(table, key=lambda r: (r == "sim", r)):
        s = table[role]
        print(f"    {role:<24} {s.rss_mb:8.0f} {s.pss_mb:8.0f} {s.cpu_pct:7.1f}")
    rest = [s for r, s in table.items() if r != "sim"]  # the engine's monitor of the server counts
    print(
        f"    {'stack without the sim':<24} {sum(s.rss_mb for s in rest):8.0f} "
        f"{sum(s.pss_mb for s in rest):8.0f} {sum(s.cpu_pct for s in rest):7.1f}"
    )


def measure_tree(label: str, tree: Path, args: argparse.Namespace) -> dict[str, Sample]:
    return measure_runs(
        f"{label} ({tree})", lambda measured: run_stack(tree, args, measured=measured), args
    )


def measure_container(args: argparse.Namespace) -> dict[str, Sample]:
    """The compose stack, the image built (or found in the cache) as make container-check."""
    check = load_container_check()
    engine = check.find_engine()
    base = check.pick_base(engine, None)
    if engine.name == "podman":
        check.fit_podman(engine, base)
    check.WORK.mkdir(parents=True, exist_ok=True)
    build_s = check.build_image(engine, base)
    print(f"container image {check.IMAGE} on {base}: built in {build_s:.0f} s ({engine.name})")
    return measure_runs(
        f"containers ({engine.name}, docker/compose.yaml)",
        lambda measured: run_container_stack(check, engine, args, measured=measured),
        args,
    )


def measure_runs(
    title: str,
    one_run: Callable[[bool], tuple[list[Sample], list[Sample], str]],
    args: argparse.Namespace,
) -> dict[str, Sample]:
    """Median tables of `args.runs` runs (after a warm-up); returns the idle one."""
    idles, drives, outcomes = [], [], []
    if args.warm_up:
        one_run(False)
    for _ in range(args.runs):
        idle, driving, outcome = one_run(True)
        idles.append(idle)
        drives.append(driving)
        outcomes.append(outcome)
    print(f"{title}:")
    report(
        f"idle, {args.idle_s:.0f} s, robot still, no browser (median of {args.runs})",
        by_role(idles),
    )
    report(f"crossing the maze ({', '.join(outcomes)}; RSS is the peak)", by_role(drives))
    return by_role(idles)


def without_sim(table: dict[str, Sample]) -> tuple[float, float]:
    """RSS MB and CPU % of the stack without the sim."""
    rest = [s for role, s in table.items() if role != "sim"]
    return sum(s.rss_mb for s in rest), sum(s.cpu_pct for s in rest)


def build_aot_kernels(tree: Path) -> None:
    """SLAM's ahead-of-time kernels in the checkout `tree`, if it has them (as `make venv`)."""
    if not (tree / "server" / "slam" / "aot.py").exists():
        return
    env = {**os.environ, "PYTHONPATH": str(tree)}
    subprocess.run([sys.executable, "-m", "server.slam.aot"], cwd=tree, env=env, check=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=None, help="git revision to measure first")
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--settle-s", type=float, default=10.0)
    parser.add_argument("--idle-s", type=float, default=10.0)
    parser.add_argument("--drive-s", type=float, default=240.0)
    parser.add_argument(
        "--no-warm-up",
        dest="warm_up",
        action="store_false",
        help="skip the unmeasured first run of each tree (it fills numba's cache)",
    )
    parser.add_argument("--warm-up-s", type=float, default=60.0, help="length of the warm-up run")
    parser.add_argument(
        "--container",
        action="store_true",
        help="also measure docker/compose.yaml's stack (image built as make container-check)",
    )
    args = parser.parse_args()
    if args.baseline:
        with tempfile.TemporaryDirectory() as tmp:
            tree = Path(tmp) / "baseline"
            subprocess.run(
                ["git", "worktree", "add", "--detach", "-q", str(tree), args.baseline],
                cwd=ROOT,
                check=True,
            )
            try:
                build_aot_kernels(tree)
                measure_tree(f"before ({args.baseline})", tree, args)
            finally:
                subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT)
    else:
        print("before: not measured here (give --baseline REF)")
    outside = measure_tree("now", ROOT, args)
    if args.container:
        inside = measure_container(args)
        (rss_out, cpu_out), (rss_in, cpu_in) = without_sim(outside), without_sim(inside)
        print(
            f"idle, the stack without the sim: containers {rss_in:.0f} MB, {cpu_in:.1f} % / "
            f"botlab demo {rss_out:.0f} MB, {cpu_out:.1f} % = RSS {rss_in / rss_out:.2f}x, "
            f"CPU {cpu_in / cpu_out:.2f}x"
        )
    else:
        print("containers: not measured here (give --container)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
