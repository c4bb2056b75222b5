"""`botlab slam run LOG --out DIR`: offline SLAM on a recorded log.

Reads BreezySLAM `.dat`, CARMEN and LCM logs; writes the map (map.png, map.pgm + map.yaml in the
ROS map_server format), the SLAM trajectory (trajectory.tum, trajectory.csv) and the odometry
trajectory (odometry.tum), with a progress bar on stderr. With `--lcm-out RUN.lcm` the run is
also an LCM log of what the SLAM node would publish (SLAM_POSE per scan, SLAM_MAP keyframes;
`server.slam.runlog`), timed like the source log.
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from pathlib import Path

from botlab.types import Pose2D
from server.slam.config import SlamConfig
from server.slam.logs import LogFormatError, read_log
from server.slam.mapio import write_csv, write_map, write_tum
from server.slam.progress import ProgressBar
from server.slam.runlog import RunLogWriter, receive_clock
from server.slam.service import ServiceConfig
from server.slam.slam import CoreSlam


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
    return config


def _run_log_writer(args: argparse.Namespace, kind: str, config: SlamConfig) -> RunLogWriter | None:
    if args.lcm_out is None:
        return None
    return RunLogWriter(
        args.lcm_out, receive_clock(args.log if kind == "lcm" else None), args.map_every_s
    )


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
    if args.lcm_out is not None and args.lcm_out.exists():
        sys.stderr.write(f"botlab slam: {args.lcm_out} exists\n")
        return 2
    slam = CoreSlam(config, mode=args.mode)
    bar = None if args.no_progress else ProgressBar(len(log), sys.stderr, label="slam ")
    trajectory: list[Pose2D] = []
    odometry: list[Pose2D] = []
    run_log = _run_log_writer(args, log.kind, config)
    factor = max(1, round(ServiceConfig().map_publish_cell_m / config.cell_size_m))
    start = time.perf_counter()
    for index, record in enumerate(log, start=1):
        trajectory.append(slam.update(record.scan, record.odom))
        if record.odom is not None:
            odometry.append(record.odom)
        if run_log is not None:
            t = record.scan.t
            run_log.add(t, trajectory[-1], functools.partial(slam.occupancy_grid, t, factor))
        if bar is not None:
            bar.update(index, index / max(time.perf_counter() - start, 1e-9))
    elapsed = time.perf_counter() - start
    if run_log is not None:
        last_t = log.records[-1].scan.t
        run_log.close(last_t, slam.occupancy_grid(last_t, factor))
    if bar is not None:
        bar.close()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    write_map(slam.occupancy_grid(), out / "map")
    write_tum(trajectory, out / "trajectory.tum")
    write_csv(trajectory, out / "trajectory.csv")
    write_tum(odometry, out / "odometry.tum")
    summary = {
        "log": str(args.log),
        "scans": len(log),
        "undecodable_messages": log.dropped,
        "seconds": round(elapsed, 3),
        "scans_per_s": round(len(log) / max(elapsed, 1e-9), 1),
        "stats": vars(slam.stats),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    sys.stdout.write(
        f"{len(log)} scans in {elapsed:.2f} s ({summary['scans_per_s']} scans/s); "
        f"wrote {out}/map.png, map.pgm, map.yaml, trajectory.tum, trajectory.csv\n"
    )
    return 0
