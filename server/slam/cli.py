"""`botlab slam run LOG --out DIR`: offline SLAM on a recorded log, with no parameters needed.

Reads BreezySLAM `.dat`, CARMEN (plain or gzip) and LCM logs; writes the map (map.png, map.pgm
+ map.yaml in the ROS map_server format), the SLAM trajectory (trajectory.tum, trajectory.csv:
the final, optimised one; trajectory_online.tum: as estimated at each scan's time), the
odometry (odometry.tum), frame.yaml (how the map frame, which starts at the robot's pose at the
first scan, lies in the log's odometry frame) and summary.json, with a progress bar on stderr.
With `--lcm-out RUN.lcm` the run is also an LCM log of what the SLAM node would have published
(SLAM_POSE per scan as estimated then, SLAM_MAP keyframes; `server.slam.runlog`), timed like
the source log.
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from botlab.types import LidarScan, Pose2D
from server.slam import jit
from server.slam.backend import OfflineRun, SlamBackend, matched_share, run_failure, run_log
from server.slam.config import SlamConfig
from server.slam.logs import LogFormatError, read_log
from server.slam.mapio import write_csv, write_map, write_tum
from server.slam.progress import ProgressBar
from server.slam.service import ServiceConfig

if TYPE_CHECKING:
    from server.slam.runlog import RunLogWriter


def parse_params(items: list[str]) -> dict[str, str]:
    """`["hole_width_mm=100", ...]` → `{"hole_width_mm": "100"}`."""
    params = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValueError(f"--param takes NAME=VALUE, not {item!r}")
        params[name.strip()] = value.strip()
    return params


def add_slam_options(parser: argparse.ArgumentParser) -> None:
    """The SLAM options shared by `botlab slam run` and `botlab eval`."""
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a SlamConfig field, e.g. --param hole_width_mm=100 (repeatable)",
    )
    parser.add_argument("--seed", type=int, default=None, help="seed of the RMHC search")
    parser.add_argument(
        "--method",
        choices=["graph", "rmhc"],
        default=None,
        help="graph: submaps, loop closure, pose graph (default); rmhc: the seed's CoreSLAM "
        "with random-mutation hill climbing on one fixed map (BreezySLAM-compatible)",
    )


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="slam_command", required=True, metavar="ACTION")
    run_parser = sub.add_parser("run", help="run SLAM on a log and write map and trajectory")
    run_parser.add_argument("log", type=Path, help="a .dat, CARMEN or LCM log")
    run_parser.add_argument("--out", type=Path, required=True, help="output directory")
    run_parser.add_argument("--format", choices=["dat", "carmen", "lcm"], default=None)
    run_parser.add_argument(
        "--mode", choices=["full_slam", "mapping_only", "action_only"], default="full_slam"
    )
    run_parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    run_parser.add_argument(
        "--lcm-out", type=Path, default=None, help="also write the run as an LCM log"
    )
    run_parser.add_argument(
        "--map-every-s", type=float, default=1.0, help="SLAM_MAP keyframe period in it (1 s)"
    )
    add_slam_options(run_parser)


def build_config(base: SlamConfig, args: argparse.Namespace) -> SlamConfig:
    """The log's suggested config with --param and --seed applied."""
    config = base.with_overrides(parse_params(args.param))
    if args.seed is not None:
        config = config.with_overrides({"seed": str(args.seed)})
    if getattr(args, "method", None) is not None:
        config = config.with_overrides({"method": args.method})
    return config


def _run_log_writer(args: argparse.Namespace, kind: str) -> _RunOutput | None:
    if args.lcm_out is None:
        return None
    # Only here: the LCM codec it loads costs 0.1 s of every start-up without --lcm-out.
    from server.slam.runlog import RunLogWriter, receive_clock

    clock = receive_clock(args.log if kind == "lcm" else None)
    return _RunOutput(RunLogWriter(args.lcm_out, clock, args.map_every_s))


class _RunOutput:
    """Feeds a `RunLogWriter` from `run_log`'s scans (maps at the node's published cell size)."""

    def __init__(self, writer: RunLogWriter) -> None:
        self.writer = writer
        self.slam: SlamBackend | None = None
        self.last_t: float | None = None

    def factor(self, slam: SlamBackend) -> int:
        return max(1, round(ServiceConfig().map_publish_cell_m / slam.cell_size_m))

    def on_scan(self, scan: LidarScan, pose: Pose2D, slam: SlamBackend) -> None:
        self.slam, self.last_t = slam, scan.t
        grid = functools.partial(slam.occupancy_grid, scan.t, self.factor(slam))
        self.writer.add(scan.t, pose, grid)

    def finish(self) -> None:
        slam, t = self.slam, self.last_t
        final = None if slam is None or t is None else slam.occupancy_grid(t, self.factor(slam))
        self.writer.close(t, final)


def run(args: argparse.Namespace) -> int:
    try:
        log = read_log(args.log, args.format)
        config = build_config(log.config, args)
    except (OSError, LogFormatError, ValueError) as exc:
        sys.stderr.write(f"botlab slam: {exc}\n")
        return 2
    if not log.records:
        sys.stderr.write(f"botlab slam: {args.log} holds no scans\n")
        return 2
    for line in repair_lines(log.repairs):
        sys.stderr.write(f"botlab slam: {args.log}: {line}\n")
    if args.lcm_out is not None and args.lcm_out.exists():
        sys.stderr.write(f"botlab slam: {args.lcm_out} exists\n")
        return 2
    bar = None if args.no_progress else ProgressBar(len(log), sys.stderr, label="slam ")
    start = time.perf_counter()
    run_out = _run_log_writer(args, log.kind)

    def progress(done: int) -> None:
        if bar is not None:
            bar.update(done, done / max(time.perf_counter() - start, 1e-9))

    on_scan = None if run_out is None else run_out.on_scan
    result = run_log(log, config, mode=args.mode, progress=progress, on_scan=on_scan)
    elapsed = time.perf_counter() - start
    if run_out is not None:
        run_out.finish()
    if bar is not None:
        bar.close()
    out: Path = args.out
    failure = run_failure(result, args.mode)
    summary = {
        "log": str(args.log),
        "method": result.config.method,
        "scans": len(log),
        "undecodable_messages": log.dropped,
        "repairs": log.repairs,
        "seconds": round(elapsed, 3),
        "scans_per_s": round(len(log) / max(elapsed, 1e-9), 1),
        "matched_share": round(matched_share(result.stats), 4),
        "failed": failure,
        "map_in_log_frame": _pose_list(result.map_in_log),
        "stats": vars(result.stats),
        "kernels": jit.compiled_by(),
    }
    out.mkdir(parents=True, exist_ok=True)
    if failure is not None:
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        sys.stderr.write(
            f"botlab slam: {args.log}: failed: {failure}; no map or trajectory written "
            f"(counters in {out}/summary.json)\n"
        )
        return 3
    write_outputs(out, result)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    sys.stdout.write(
        f"{len(log)} scans in {elapsed:.2f} s ({summary['scans_per_s']} scans/s, "
        f"{result.config.method}); wrote {out}/map.png, map.pgm, map.yaml, frame.yaml, "
        "trajectory.tum, trajectory.csv\n"
    )
    return 0


REPAIR_TEXT = {
    "unordered_scan_stamps": "scan stamps that cannot order the scans (equal, zero, negative "
    "or going backwards)",
    "scans_restamped_in_line_order": "scans read in line order and restamped",
    "scan_stamps_out_of_order_sorted": "scan stamps out of order (the scans sorted by time)",
    "odometry_lines_repeating_a_scan_pose": "ODOM lines repeating a scan's pose, not used as "
    "motion",
    "scan_gaps_without_odometry": "gaps between scans without an ODOM increment",
    "scans_without_usable_odometry": "scans mapped without odometry (constant-velocity "
    "motion model)",
}


def repair_lines(repairs: dict[str, int]) -> list[str]:
    """What a reader repaired, one line per kind: `"<count> <what>"`."""
    return [f"repaired: {count} {REPAIR_TEXT.get(name, name)}" for name, count in repairs.items()]


def _pose_list(pose: Pose2D) -> list[float]:
    return [round(pose.x, 6), round(pose.y, 6), round(pose.theta, 9)]


def write_outputs(out: Path, result: OfflineRun) -> None:
    """Map, trajectories and the map frame's place in the log's frame, into `out`."""
    out.mkdir(parents=True, exist_ok=True)
    write_map(result.grid, out / "map")
    write_tum(result.trajectory, out / "trajectory.tum")
    write_csv(result.trajectory, out / "trajectory.csv")
    write_tum(result.online, out / "trajectory_online.tum")
    write_tum(result.odometry, out / "odometry.tum")
    frame = {
        "map_frame_in_log_frame": _pose_list(result.map_in_log),
        "note": "The map frame is the robot's pose at the first scan. A map-frame pose p is "
        "T ⊕ p in the log's odometry frame, T = map_frame_in_log_frame [x m, y m, theta rad].",
    }
    (out / "frame.yaml").write_text(yaml.safe_dump(frame, sort_keys=False, allow_unicode=True))
