"""SLAM speed on BreezySLAM's exp2.dat with BreezySLAM's defaults (800 px / 32 m, 1000 iterations).

Prints the median scans/s of a few full runs (after a warm-up that loads the numba cache), the
reference figure of the C BreezySLAM on this machine (about 200 scans/s), an in-run baseline
(the same kernels run as plain Python/NumPy, without numba, on the first scans), the ratios,
and the memory peak.

    .venv/bin/python bench/slam.py [--runs 5] [--log PATH]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time
import tracemalloc
import warnings
from dataclasses import replace
from pathlib import Path

from server.slam import grid, rmhc, slam
from server.slam.logs import SlamLog, read_dat

ROOT = Path(__file__).resolve().parents[1]

DEFAULT_LOG = ROOT.parent / "shared" / "datasets" / "breezyslam" / "exp2.dat"
C_BREEZYSLAM_SCANS_PER_S = 200.0
"""The C BreezySLAM on exp2.dat with its defaults on this 2-core machine (the issue's figure)."""
PYTHON_BASELINE_SCANS = 8


def run_once(log: SlamLog, limit: int | None = None) -> float:
    """One SLAM run over the log (or its first `limit` scans); returns scans/s."""
    records = log.records[:limit] if limit else log.records
    core = slam.CoreSlam(log.config)
    start = time.perf_counter()
    for record in records:
        core.update(record.scan, record.odom)
    return len(records) / (time.perf_counter() - start)


def python_baseline(log: SlamLog) -> float:
    """The same algorithm with every kernel run as plain Python (numba's py_func)."""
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
            return run_once(log, PYTHON_BASELINE_SCANS)
    finally:
        for module, name, fn in saved:
            setattr(module, name, fn)


def node_config_rate(duration_s: float = 30.0) -> tuple[float, int]:
    """scans/s of the node's config (1.25 cm cells, bilinear) on fake-bot maze scans."""
    from bot.sim import FakeBot
    from bot.world import load_world
    from server.eval.route import RouteFollower, plan_route
    from server.slam.config import MAEBOT_NODE
    from server.slam.timeline import PoseTimeline

    world = load_world("maze")
    bot = FakeBot(world, seed=1)
    follower = RouteFollower(plan_route(world, world.start, length_m=10.0, seed=1))
    odometry = PoseTimeline(max_gap_s=0.5)
    records = []
    while bot.t < duration_s:
        bot.command_velocity(*follower.command(bot.true_pose))
        out = bot.advance(0.02)
        for pose in out.odometry:
            odometry.append(pose)
        records += [(scan, odometry.at(scan.t)) for scan in out.scans]
    core = slam.CoreSlam(MAEBOT_NODE)
    start = time.perf_counter()
    for scan, odom in records:
        core.update(scan, odom)
    return len(records) / (time.perf_counter() - start), len(records)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--log", type=Path, default=DEFAULT_LOG)
    args = parser.parse_args()
    log = read_dat(args.log)
    c = log.config
    print(
        f"log {args.log.name}: {len(log)} scans; map {c.map_size_pixels} px / "
        f"{c.map_size_meters} m, max_search_iter {c.max_search_iter}, "
        f"sigma {c.sigma_xy_mm} mm / {c.sigma_theta_deg} deg, hole {c.hole_width_mm} mm"
    )
    warm = time.perf_counter()
    run_once(log, 5)
    print(f"warm-up (numba cache load or compile): {time.perf_counter() - warm:.2f} s")
    rates = [run_once(log) for _ in range(args.runs)]
    median = statistics.median(rates)
    print(f"numba kernels: median {median:.0f} scans/s over {args.runs} runs ", end="")
    print(f"(min {min(rates):.0f}, max {max(rates):.0f})")
    traced = SlamLog(log.kind, log.records, replace(c, no_return_range_m=4.0), log.truth)
    zero_rates = [run_once(traced) for _ in range(args.runs)]
    print(
        f"  with 0 readings traced as free to 4 m as BreezySLAM does: median "
        f"{statistics.median(zero_rates):.0f} scans/s"
    )
    tracemalloc.start()
    run_once(log)
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    python_rate = python_baseline(log)
    print(f"in-run baseline, same kernels as plain Python: {python_rate:.2f} scans/s", end=" ")
    print(f"(first {PYTHON_BASELINE_SCANS} scans)")
    node_rate, node_scans = node_config_rate()
    print(
        f"node config (1600 px / 20 m, bilinear) on {node_scans} fake-bot maze scans: "
        f"{node_rate:.0f} scans/s (the fake bot at --speed 4 sends 32 scans/s)"
    )
    print(f"reference: C BreezySLAM on this machine ~{C_BREEZYSLAM_SCANS_PER_S:.0f} scans/s")
    print(f"ratio vs C BreezySLAM: {median / C_BREEZYSLAM_SCANS_PER_S:.2f}x")
    print(f"ratio vs plain Python: {median / python_rate:.0f}x")
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"memory: peak RSS {peak_mb:.0f} MB (whole process), Python allocations peak ", end="")
    print(f"{traced_peak / 1e6:.1f} MB during the timed runs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
