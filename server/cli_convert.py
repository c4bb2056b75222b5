"""`botlab convert SRC OUT.lcm`: BreezySLAM .dat, CARMEN (.log, .clf, .gz) or MCAP → LCM log."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", type=Path, help="a .dat, CARMEN or .mcap file")
    parser.add_argument("out", type=Path, help="the LCM log to write")
    parser.add_argument(
        "--format", choices=["dat", "carmen", "mcap"], default=None, help="source format"
    )


def run(args: argparse.Namespace) -> int:
    from server.recording.convert import convert
    from server.slam.logs import LogFormatError

    try:
        result = convert(args.source, args.out, args.format)
    except (OSError, ValueError, LogFormatError) as exc:
        sys.stderr.write(f"botlab convert: {exc}\n")
        return 2
    written = ", ".join(f"{c} {n}" for c, n in sorted(result.messages.items()))
    sys.stdout.write(f"{result.path}: {written or 'no messages'}\n")
    if result.skipped:
        skipped = ", ".join(f"{t} {n}" for t, n in sorted(result.skipped.items()))
        sys.stdout.write(f"skipped (no MBot type): {skipped}\n")
    if result.slam_params:
        params = " ".join(f"--param {p}" for p in result.slam_params)
        sys.stdout.write(
            f"SLAM on it with this sensor's settings: botlab slam run {args.out} "
            f"--out DIR {params}\n"
        )
    return 0
