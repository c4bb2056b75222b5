"""`botlab export LOG --mcap OUT.mcap`: an LCM log as MCAP for Foxglove."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="an LCM event log")
    parser.add_argument("--mcap", type=Path, required=True, help="the MCAP file to write")
    parser.add_argument(
        "--laser-offset-x-m", type=float, default=0.0, help="lidar ahead of base_link, m (0)"
    )
    parser.add_argument("--no-raw", action="store_true", help="leave out the raw LCM channels")
    parser.add_argument("--force", action="store_true", help="overwrite the MCAP file")


def run(args: argparse.Namespace) -> int:
    from botlab.recording.mcap_export import export_mcap

    try:
        result = export_mcap(
            args.log,
            args.mcap,
            laser_offset_x_m=args.laser_offset_x_m,
            include_raw=not args.no_raw,
            overwrite=args.force,
        )
    except (OSError, ValueError) as exc:
        sys.stderr.write(f"botlab export: {exc}\n")
        return 2
    total = sum(result.messages.values())
    bad = sum(result.undecodable.values())
    sys.stdout.write(
        f"{result.path}: {total} messages on {len(result.messages)} topics from "
        f"{result.events} LCM events{f'; {bad} did not decode (kept raw)' if bad else ''}\n"
    )
    return 0
