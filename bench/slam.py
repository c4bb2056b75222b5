"""SLAM benchmark: the graph method beside the seed's RMHC-only mode, in the same run.

Sections (all by default; `--only NAME` repeats):

- `radish`: the ten Radish logs (`../shared/datasets/radish/`), tuning and validation apart,
  scans from FLASER, odometry from ODOM only, no options (`server.eval.reference`, as
  `botlab eval reference`): ATE against the FLASER poses after SE(2) alignment, relation
  errors between consecutive scans and across loops, scans/s, closures accepted / rejected,
  odometry's ATE; the seed's rmhc on Intel and ACES; map pictures in `artifacts/slam/`.
  `--drop-odometry`: every log without its odometry (scan matching alone).
- `building`: a 2000-scan CARMEN log of the office written here (361 beams over 180°, 5 Hz:
  400 s of log), SLAM time against the log's duration (the target: ≥ 10× real time).
- `office`: the office world, two figure eights (≥ 15 min), relation errors on the two
  truth-made sets (1 s apart; loops: < 2 m apart, > 20 m along the path), wall agreement,
  ATE cross-checked with evo.
- `maze`: the 180 s maze drive of `botlab eval sim`, ATE.
- `memory`: RSS after 15 and 30 minutes of figure eights in the office (the same area).
- `live`: the SLAM node on LCM beside `botlab sim --world office --speed 2` (a process),
  figure eights steered by the true pose: scans processed and dropped as stale, the wall time
  from a LIDAR message to its SLAM_POSE (p50 / p95), the node's CPU share, ATE; graph and
  rmhc-only in the same run.
- `startup`: `botlab slam run exp2.dat` as a whole process (`/usr/bin/time`), median of at
  least 5 runs, beside numba's JIT with its cache filled (`BOTLAB_SLAM_JIT=1`).
- `exp2`: scans/s on BreezySLAM's exp2.dat, and the seed's kernels run as plain Python.

    .venv/bin/python bench/slam.py [--only radish --only building ...] [--runs 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import random
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import psutil

from botlab.types import Pose2D
from server.eval.metrics import (
    OCCUPIED_LOG_ODDS,
    align_se2,
    associate,
    ate,
    loop_relations_from_truth,
    published_cells,
    relation_metric,
    relations_from_truth,
    wall_agreement,
)
from server.slam import grid, jit, rmhc, slam
from server.slam.backend import run_log
from server.slam.config import MAEBOT_NODE
from server.slam.logs import (
    SlamLog,
    carmen_flaser_line,
    carmen_odom_line,
    read_dat,
    read_log,
    without_odometry,
)
from server.slam.mapio import write_map

ROOT = Path(__file__).resolve().parents[1]
DATA = next(
    (p / "shared" / "datasets" for p in ROOT.parents if (p / "shared" / "datasets").is_dir()),
    ROOT.parent / "shared" / "datasets",
)
"""`shared/datasets` beside the checkout (or a worktree's checkout)."""
ARTIFACTS = ROOT / "artifacts" / "slam"
PYTHON_BASELINE_SCANS = 8
SECTIONS = ("radish", "building", "office", "maze", "memory", "live", "startup", "exp2")


def aligned_ate_m(estimate: list[Pose2D], reference: list[Pose2D]) -> float:
    return ate(estimate, reference, align=True, max_gap_s=100.0).rmse_m


RADISH_TUNING = ("intel", "aces", "freiburg-101", "fhw", "freiburg-campus")
"""Radish logs the defaults may be tuned on."""
RADISH_VALIDATION = ("acapulco", "seattle", "belgioioso", "orebro", "infinite-corridor")
"""Radish logs never tuned on (set aside before any tuning; three with broken clocks)."""


def bench_radish(
    logs: list[str] | None = None,
    baseline: dict[str, str] | None = None,
    *,
    drop_odometry: bool = False,
) -> None:
    """The Radish logs (`logs`: only these); with `baseline`, each also run with those
    overrides in the same run, printed as `baseline:` lines; with `drop_odometry`, every log
    without its odometry (scan matching alone: `logs.without_odometry`)."""
    from server.eval.reference import format_run, run_reference_log

    print(
        "== Radish logs, no options: ATE after SE(2) alignment and relation errors against the "
        "FLASER poses (targets: ATE 0.10 m; broken clocks 0.30 m; ACES 0.20 m; no relation "
        "over 0.5 m; 100 scans/s)"
    )
    if drop_odometry:
        print("  (odometry removed from every log: scan matching alone)")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    for split, names in (("tuning", RADISH_TUNING), ("validation", RADISH_VALIDATION)):
        print(f"  -- {split} logs")
        for name in names:
            if logs is not None and name not in logs:
                continue
            path = DATA / "radish" / f"{name}-corrected.log.gz"
            if not path.exists():
                print(f"  {name}: {path} missing, not measured here")
                continue
            log = read_log(path)
            if drop_odometry:
                log = without_odometry(log)
            if baseline:
                before, _ = run_reference_log(path, log=log, overrides=baseline)
                print(
                    f"  baseline {format_run(before)} (load {os.getloadavg()[0]:.1f})", flush=True
                )
            result, run = run_reference_log(path, log=log)
            suffix = "_noodom" if drop_odometry else ""
            write_map(run.grid, ARTIFACTS / f"{name}_graph{suffix}")
            print(f"  {format_run(result)} (load {os.getloadavg()[0]:.1f})", flush=True)
            stats = vars(run.stats)
            if "loop_stretch_max" in stats:
                print(
                    "    chain stretch: largest rise of a kept batch "
                    f"{stats['loop_stretch_max']:.1f} (bound graph.stretch_chi2), "
                    f"closures withdrawn {stats['loop_withdrawn_stretch']}",
                    flush=True,
                )
            if "keyframes_merged" in stats:
                print(
                    f"    keyframes: {stats['keyframes']} in the graph, "
                    f"{stats['keyframes_merged']} merged into old ones, "
                    f"{stats['keyframes_pruned']} not added standing (graph.prune_keyframes)",
                    flush=True,
                )
            if name in ("intel", "aces") and not drop_odometry:
                start = time.perf_counter()
                rmhc_run = run_log(log, log.config.with_overrides({"method": "rmhc"}))
                seconds = time.perf_counter() - start
                to_map = rmhc_run.map_in_log.inverse()
                reference = [dataclasses.replace(to_map.compose(p), t=p.t) for p in log.laser_poses]
                write_map(rmhc_run.grid, ARTIFACTS / f"{name}_rmhc")
                print(
                    f"    {name} rmhc-only (the seed): ATE "
                    f"{aligned_ate_m(rmhc_run.trajectory, reference):.3f} m in {seconds:.1f} s"
                )
    print("  maps: artifacts/slam/<log>_graph.png")


def write_building_log(path: Path, scans: int = 2000, rate_hz: float = 5.0) -> float:
    """The fake bot's figure eights in the office as a CARMEN log; returns its duration, s."""
    from bot.sim import FakeBot
    from bot.sim.office_drive import fan_ranges, figure_eights
    from bot.world import load_world
    from server.eval.route import FollowerConfig, RouteFollower

    world = load_world("office")
    bot = FakeBot(world, seed=2)
    follower = RouteFollower(figure_eights(2), FollowerConfig(speed_m_s=0.3, lookahead_m=0.3))
    rng = np.random.default_rng(2)
    lines = []
    next_odom = next_scan = 0.0
    written = 0
    while written < scans:
        bot.command_velocity(*follower.command(bot.true_pose))
        bot.advance(0.02)
        odom = dataclasses.replace(bot.odometry_pose, t=bot.t)
        if bot.t >= next_odom:
            lines.append(carmen_odom_line(odom))
            next_odom += 0.1
        if bot.t >= next_scan:
            lines.append(carmen_flaser_line(fan_ranges(world, bot.true_pose, rng=rng), odom))
            next_scan += 1.0 / rate_hz
            written += 1
    path.write_text("\n".join(lines) + "\n")
    return scans / rate_hz


def bench_building() -> None:
    print("== Building log: 2000 scans, 361 beams over 180 deg (target <= 40 s, >= 10x real time)")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "office.log"
        duration = write_building_log(path)
        log = read_log(path)
        for method in ("graph", "rmhc"):
            start, cpu = time.perf_counter(), time.process_time()
            run = run_log(log, log.config.with_overrides({"method": method}))
            seconds = time.perf_counter() - start
            cpu = time.process_time() - cpu
            print(
                f"  {method:5s}: {seconds:.1f} s wall ({cpu:.1f} s CPU) for {len(log)} scans = "
                f"{duration / seconds:.1f}x real time ({duration:.0f} s of log); "
                f"stats {_short_stats(run.stats)}"
            )


def _short_stats(stats: object) -> str:
    wanted = (
        "keyframes",
        "loop_closures",
        "loop_candidates",
        "loop_skipped_repeat",
        "loop_rejected_inconsistent",
        "loop_withdrawn",
        "loop_withdrawn_stretch",
        "poor_matches",
    )
    values = vars(stats)
    return ", ".join(f"{k} {values[k]}" for k in wanted if k in values)


def office_run(
    method: str, laps: int = 2, duration_s: float = 1000.0, params: dict[str, str] | None = None
) -> object:
    from bot.sim.office_drive import figure_eights
    from bot.world import load_world
    from server.eval.route import FollowerConfig
    from server.eval.sim import run_sim

    world = load_world("office")
    config = MAEBOT_NODE.with_overrides({"method": method, **(params or {})})
    if method == "rmhc":  # the seed's fixed map, enlarged by hand to hold the office
        config = dataclasses.replace(
            config,
            map_size_pixels=4800,
            map_size_meters=60.0,
            map_center_x_m=22.0,
            map_center_y_m=17.0,
        )
    follower = FollowerConfig(speed_m_s=0.3, lookahead_m=0.3)
    return run_sim(
        world,
        duration_s=duration_s,
        seed=1,
        config=config,
        route=figure_eights(laps),
        follower=follower,
    )


def bench_office() -> None:
    from bot.world import load_world

    print("== Office, two figure eights (targets: both relation sets <= 0.03 m, loop set 10x")
    print("   better than RMHC-only and odometry, >= 95 % of walls within one cell)")
    world = load_world("office")
    for method in ("graph", "rmhc"):
        start = time.perf_counter()
        result = office_run(method)
        seconds = time.perf_counter() - start
        truth = result.truth  # type: ignore[attr-defined]
        steps = relations_from_truth(truth, spacing_s=1.0)
        loops = loop_relations_from_truth(truth)
        rows = [("SLAM", result.slam), ("odometry", result.odometry)]  # type: ignore[attr-defined]
        if method == "rmhc":
            rows = rows[:1]
        for name, poses in rows:
            step = relation_metric(poses, steps)
            loop = relation_metric(poses, loops)
            label = f"{method} {name}" if name == "SLAM" else name
            print(
                f"  {label:13s}: relations 1 s {step.trans_mean_m:.4f} m ({step.count}), "
                f"loops {loop.trans_mean_m:.4f} m ({loop.count}), ATE "
                f"{ate(poses, truth).rmse_m:.3f} m"
            )
        grid_ = result.grid  # type: ignore[attr-defined]
        coarse = published_cells(grid_)
        aligned = align_se2(associate(result.slam, truth))  # type: ignore[attr-defined]
        shares = [
            wall_agreement(
                coarse.cells,
                (coarse.origin_x_m, coarse.origin_y_m),
                coarse.cell_size_m,
                world.occupied,
                (world.origin_x_m, world.origin_y_m),
                world.resolution_m,
                occupied_above=OCCUPIED_LOG_ODDS,
                transform=transform,
            )
            for transform in (None, aligned)
        ]
        print(
            f"  {method} map: {shares[0][0] * 100:.1f} % of {shares[0][1]} occupied cells "
            f"(p > 0.65, 2.5 cm as published) within one cell of a true wall, "
            f"{shares[1][0] * 100:.1f} % after the SE(2) alignment of the trajectory; "
            f"{seconds:.0f} s wall time"
        )
        write_map(coarse, ARTIFACTS / f"office_{method}")
        if method == "graph":
            _evo_check(result.slam, truth)  # type: ignore[attr-defined]


def _evo_check(estimate: list[Pose2D], truth: list[Pose2D]) -> None:
    """ATE with evo (associated by time, SE(2)-aligned) beside ours."""
    try:
        from evo.core import metrics, sync
        from evo.core.trajectory import PoseTrajectory3D
    except ImportError:
        print("  evo not installed: cross-check not measured here")
        return

    def traj(poses: list[Pose2D]) -> PoseTrajectory3D:
        xyz = np.array([[p.x, p.y, 0.0] for p in poses])
        quat = np.array([[math.cos(p.theta / 2), 0, 0, math.sin(p.theta / 2)] for p in poses])
        return PoseTrajectory3D(xyz, quat, np.array([p.t for p in poses]))

    ref, est = sync.associate_trajectories(traj(truth), traj(estimate), max_diff=0.02)
    est.align(ref, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    ours = ate(estimate, truth, align=True).rmse_m
    print(
        f"  evo APE RMSE {ape.get_statistic(metrics.StatisticsType.rmse):.4f} m; ours {ours:.4f} m"
    )


def bench_maze() -> None:
    from bot.world import load_world
    from server.eval.sim import run_sim

    print("== Maze, 180 s drive (target: no worse than today, ATE <= 10 mm)")
    world = load_world("maze")
    for method in ("graph", "rmhc"):
        result = run_sim(
            world, duration_s=180.0, seed=1, config=MAEBOT_NODE.with_overrides({"method": method})
        )
        print(f"  {method:5s}: ATE {ate(result.slam, result.truth).rmse_m * 1000:.1f} mm")


def bench_memory() -> None:
    from bot.sim.office_drive import figure_eights
    from bot.world import load_world
    from server.eval.sim import run_sim

    print("== Memory: RSS after 15 and 30 min of figure eights in the office (target <= 1.1x)")
    process = psutil.Process()
    marks: dict[int, float] = {}

    def sample(t_s: float, _slam: object) -> None:
        for minute in (15, 30):
            if minute not in marks and t_s >= 60.0 * minute:
                marks[minute] = process.memory_info().rss / 1e6

    run_sim(load_world("office"), duration_s=1801.0, seed=3, route=figure_eights(8), on_scan=sample)
    if len(marks) == 2:
        print(
            f"  RSS {marks[15]:.0f} MB at 15 min, {marks[30]:.0f} MB at 30 min: "
            f"{marks[30] / marks[15]:.2f}x (the drive keeps every pose for the report)"
        )


def _live_run(method: str, wall_s: float, speed: float) -> str:
    """One live run of the SLAM node (this thread) beside the sim (a process); its figures."""
    from bot.cli import sim_command
    from bot.sim.office_drive import figure_eights
    from bot.world import load_world
    from botlab import channels
    from botlab.bus import Bus
    from botlab.codec import pose_from_lcm, twist_to_lcm
    from botlab.types import Twist2D
    from lcmtypes import lidar_t, pose2D_t
    from server.eval.route import RouteFollower, steer_for
    from server.slam import node as slam_node

    url = f"udpm://239.255.76.67:{random.randrange(20000, 60000)}?ttl=0"
    world = load_world("office")
    start = world.start
    command = sim_command(world="office", speed=speed, seed=1, lcm_url=url)
    sim = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        parser = argparse.ArgumentParser()
        slam_node.configure(parser)
        origin = [str(v) for v in (start.x, start.y, start.theta)]
        args = parser.parse_args(["--lcm-url", url, "--odom-origin", *origin, "--method", method])
        node = slam_node.SlamNode(Bus(url), slam_node.build_service(args))
        listener = Bus(url)
        scan_wall: dict[int, float] = {}
        lags_s: list[float] = []
        truth: list[Pose2D] = []
        estimate: list[Pose2D] = []

        def on_scan(msg: lidar_t) -> None:
            scan_wall[msg.utime] = time.monotonic()

        def on_pose(msg: pose2D_t) -> None:
            estimate.append(pose_from_lcm(msg))
            if msg.utime in scan_wall:
                lags_s.append(time.monotonic() - scan_wall[msg.utime])

        listener.subscribe(channels.LIDAR, lidar_t, on_scan)
        listener.subscribe(channels.SLAM_POSE, pose2D_t, on_pose)
        listener.subscribe(channels.TRUE_POSE, pose2D_t, lambda m: truth.append(pose_from_lcm(m)))
        listener.start()

        def send(vx: float, wz: float, t: float) -> None:
            listener.publish(channels.MBOT_VEL_CMD, twist_to_lcm(Twist2D(vx, wz, t)))

        cpu0, began = time.thread_time(), time.monotonic()
        steer_for(
            wall_s, RouteFollower(figure_eights(4)), truth, send, lambda: node.spin_once(0.005)
        )
        cpu_share = (time.thread_time() - cpu0) / (time.monotonic() - began)
        listener.close()
        node.bus.close()
    finally:
        sim.terminate()
        sim.wait(timeout=10)
    counters, stats = node.service.counters, node.service.slam.stats
    sim_s = truth[-1].t - truth[0].t if truth else 0.0
    lag = np.percentile(lags_s, [50, 95]) * 1000 if lags_s else [math.nan, math.nan]
    return (
        f"  {method:5s}: {sim_s:.0f} s sim in {wall_s:.0f} s wall ({sim_s / wall_s:.2f}x); "
        f"{counters.scans_in} scans in, {stats.processed} processed, {counters.stale_dropped} "
        f"dropped as stale; LIDAR -> SLAM_POSE p50 / p95 {lag[0]:.0f} / {lag[1]:.0f} ms; "
        f"node {cpu_share * 100:.0f} % of a core; ATE {ate(estimate, truth).rmse_m * 1000:.0f} mm "
        f"({ate(estimate, truth, align=True).rmse_m * 1000:.0f} mm aligned) "
        f"(load {os.getloadavg()[0]:.1f})"
    )


def bench_live(wall_s: float = 120.0, speed: float = 2.0) -> None:
    print(f"== Live: the SLAM node beside `botlab sim --world office --speed {speed:g}`")
    for method in ("graph", "rmhc"):
        print(_live_run(method, wall_s, speed), flush=True)


def _timed_run(exe: Path, log: Path, method: str, env: dict[str, str]) -> tuple[float, float, str]:
    """Wall and CPU (user + sys) seconds of one `botlab slam run` by `/usr/bin/time` (by the
    clock and the child's rusage where it is missing), and how its kernels ran."""
    timer = Path("/usr/bin/time")
    with tempfile.TemporaryDirectory() as tmp:
        command = [str(exe), "slam", "run", str(log), "--out", tmp, "--no-progress"]
        command += ["--method", method]
        if timer.exists():
            command = [str(timer), "-f", "%e %U %S", *command]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        done = subprocess.run(command, check=True, capture_output=True, text=True, env=env)
        wall_s = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        if timer.exists():
            wall, user, system = done.stderr.strip().splitlines()[-1].split()
            wall_s, cpu_s = float(wall), float(user) + float(system)
        kernels = json.loads((Path(tmp) / "summary.json").read_text()).get("kernels", "?")
    return wall_s, cpu_s, kernels


def bench_startup(runs: int) -> None:
    print("== Start-up: `botlab slam run exp2.dat` as a whole process (target <= 2 s wall)")
    log = DATA / "breezyslam" / "exp2.dat"
    exe = ROOT / ".venv" / "bin" / "botlab"
    modes = {"default": {}, "numba JIT, cache filled (baseline)": {jit.JIT_ENV: "1"}}
    graph_walls: list[float] = []
    for method in ("graph", "rmhc"):
        for label, extra in modes.items():
            env = {**os.environ, **extra}
            _timed_run(exe, log, method, env)  # page cache; fills numba's cache if stale
            walls, cpus, kernels = [], [], set()
            for _ in range(runs):
                wall_s, cpu_s, how = _timed_run(exe, log, method, env)
                walls.append(wall_s)
                cpus.append(cpu_s)
                kernels.add(how)
            if method == "graph" and not extra:
                graph_walls = walls
            print(
                f"  {method:5s} {label}: median {statistics.median(walls):.2f} s wall, "
                f"{statistics.median(cpus):.2f} s CPU over {runs} runs "
                f"(kernels: {', '.join(sorted(kernels))}; load {os.getloadavg()[0]:.1f})"
            )
    c_runs = breezyslam_runs(log, runs)
    if isinstance(c_runs, str):
        print(f"  C BreezySLAM example: not measured here ({c_runs})")
        return
    walls, cpus = c_runs
    print(
        f"  C BreezySLAM (the seed's library, examples/log2pgm.py exp2 1 9999), same run: median "
        f"{statistics.median(walls):.2f} s wall, {statistics.median(cpus):.2f} s CPU over "
        f"{runs} runs (load {os.getloadavg()[0]:.1f})"
    )
    ours = statistics.median(graph_walls)
    print(
        f"  graph vs C BreezySLAM, whole process: {statistics.median(walls) / ours:.2f}x "
        "faster (target 2.5x)"
    )


BREEZYSLAM_SOURCE = DATA.parent / "baselines" / "breezyslam"
BREEZYSLAM_BUILD = ARTIFACTS / "breezyslam"


def breezyslam_python() -> Path | str:
    """A scratch virtual environment with the C BreezySLAM built from
    `../shared/baselines/breezyslam` (SOURCE.md), built once into `artifacts/slam/`; or why
    it could not be built."""
    python = BREEZYSLAM_BUILD / "venv" / "bin" / "python"
    if python.exists():
        return python
    if not BREEZYSLAM_SOURCE.is_dir():
        return f"{BREEZYSLAM_SOURCE} missing"
    import shutil

    BREEZYSLAM_BUILD.mkdir(parents=True, exist_ok=True)
    src = BREEZYSLAM_BUILD / "src"
    shutil.rmtree(src, ignore_errors=True)
    shutil.copytree(BREEZYSLAM_SOURCE, src)
    for path in src.rglob("*"):
        path.chmod(path.stat().st_mode | 0o200)
    try:
        subprocess.run([sys.executable, "-m", "venv", str(python.parents[1])], check=True)
        pip = [str(python.parent / "pip"), "install", "--quiet"]
        subprocess.run([*pip, "numpy", "setuptools"], check=True, capture_output=True)
        subprocess.run([*pip, "."], check=True, capture_output=True, cwd=src / "python")
    except (subprocess.CalledProcessError, OSError) as exc:
        shutil.rmtree(python.parents[1], ignore_errors=True)
        return f"build failed: {exc}"
    return python


def breezyslam_runs(log: Path, runs: int) -> tuple[list[float], list[float]] | str:
    """Wall and CPU seconds of the seed's C BreezySLAM example on `log` (a .dat), `runs`
    times after one warm-up run; or why it was not measured."""
    python = breezyslam_python()
    if isinstance(python, str):
        return python
    example = BREEZYSLAM_SOURCE / "examples" / "log2pgm.py"
    timer = Path("/usr/bin/time")
    walls, cpus = [], []
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / log.name).symlink_to(log)
        command = [str(python), str(example), log.stem, "1", "9999"]
        if timer.exists():
            command = [str(timer), "-f", "%e %U %S", *command]
        for k in range(runs + 1):
            start = time.perf_counter()
            done = subprocess.run(command, check=True, capture_output=True, text=True, cwd=tmp)
            wall_s = time.perf_counter() - start
            cpu_s = float("nan")
            if timer.exists():
                wall, user, system = done.stderr.strip().splitlines()[-1].split()
                wall_s, cpu_s = float(wall), float(user) + float(system)
            if k > 0:
                walls.append(wall_s)
                cpus.append(cpu_s)
    return walls, cpus


def run_rmhc(log: SlamLog, limit: int | None = None) -> float:
    records = log.records[:limit] if limit else log.records
    core = slam.CoreSlam(dataclasses.replace(log.config, method="rmhc"))
    start = time.perf_counter()
    for record in records:
        core.update(record.scan, record.odom)
    return len(records) / (time.perf_counter() - start)


def python_baseline(log: SlamLog) -> float:
    """The seed's kernels run as plain Python (numba's py_func), on the first scans."""
    patches = [
        (grid, "_trace_ray"),
        (grid, "scan_score"),
        (grid, "scan_score_bilinear"),
        (rmhc, "scan_score"),
        (rmhc, "scan_score_bilinear"),
        (rmhc, "_score"),
        (rmhc, "_uniform"),
        (rmhc, "_normal_pair"),
        (grid, "map_update"),
        (slam, "map_update"),
        (slam, "rmhc_search"),
        (slam, "occupied_fraction"),
    ]
    saved = [(module, name, getattr(module, name)) for module, name in patches]
    try:
        for module, name, fn in saved:
            setattr(module, name, fn.py_func)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # uint64 wrap-around in the generator is intended
            return run_rmhc(log, PYTHON_BASELINE_SCANS)
    finally:
        for module, name, fn in saved:
            setattr(module, name, fn)


def bench_exp2(runs: int) -> None:
    print("== exp2.dat (BreezySLAM defaults for rmhc)")
    log = read_dat(DATA / "breezyslam" / "exp2.dat")
    run_rmhc(log, 5)
    rates = [run_rmhc(log) for _ in range(runs)]
    graph_rates = []
    for _ in range(runs):
        start = time.perf_counter()
        run_log(log, log.config)
        graph_rates.append(len(log) / (time.perf_counter() - start))
    python_rate = python_baseline(log)
    print(
        f"  rmhc-only: median {statistics.median(rates):.0f} scans/s; graph: median "
        f"{statistics.median(graph_rates):.0f} scans/s (incl. loop closure)"
    )
    print(f"  in-run baseline, the seed's kernels as plain Python: {python_rate:.2f} scans/s")
    print("  C BreezySLAM: not measured here (not built on this machine)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--only", action="append", choices=SECTIONS, default=None)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument(
        "--logs", default=None, help="radish: only these logs, comma-separated (e.g. intel,aces)"
    )
    parser.add_argument(
        "--baseline",
        action="append",
        default=[],
        metavar="K=V",
        help="radish: also run each log with this override, in the same run (repeatable)",
    )
    parser.add_argument(
        "--drop-odometry",
        action="store_true",
        help="radish: remove every log's odometry first (scan matching alone; the baseline too)",
    )
    args = parser.parse_args()
    logs = None if args.logs is None else [n.strip() for n in args.logs.split(",") if n.strip()]
    unknown = sorted(set(logs or ()) - set(RADISH_TUNING) - set(RADISH_VALIDATION))
    if unknown:
        parser.error(f"--logs: unknown Radish logs {', '.join(unknown)}")
    baseline = dict(kv.split("=", 1) for kv in args.baseline if "=" in kv)
    sections = args.only or list(SECTIONS)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    for name in sections:
        if name == "radish":
            bench_radish(logs, baseline, drop_odometry=args.drop_odometry)
        elif name == "building":
            bench_building()
        elif name == "office":
            bench_office()
        elif name == "maze":
            bench_maze()
        elif name == "memory":
            bench_memory()
        elif name == "live":
            bench_live()
        elif name == "startup":
            bench_startup(max(args.runs, 5))
        else:
            bench_exp2(args.runs)
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
