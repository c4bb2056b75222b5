"""`botlab world generate`: an office-like floor nobody tuned on, as a ROS map_server world.

    botlab world generate --seed 3 --size 60x60 --out floors/floor-3.yaml
    botlab sim --world floors/floor-3.yaml        # or: botlab demo --world floors/floor-3.yaml

See `bot/floors.py` for what a floor holds. The same seed and size give the same files.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="world_command", required=True, metavar="ACTION")
    gen = sub.add_parser(
        "generate",
        help="write a generated office floor (YAML + PGM)",
        description="write a generated office floor: rooms, doors, corridor loops, clutter",
    )
    gen.add_argument("--seed", type=int, default=0, help="seed of the floor (default 0)")
    gen.add_argument(
        "--size", default="60x60", help="WIDTHxHEIGHT in metres, 12 to 400 a side (default 60x60)"
    )
    gen.add_argument(
        "--resolution-m", type=float, default=0.05, help="metres per pixel (default 0.05)"
    )
    gen.add_argument(
        "--out",
        type=Path,
        default=None,
        help="the YAML to write (the PGM goes beside it; default floor-SEED-WxH.yaml here)",
    )


def run(args: argparse.Namespace) -> int:
    from bot.floors import FloorSpec, generate_floor, parse_size, write_floor

    try:
        width_m, height_m = parse_size(args.size)
        spec = FloorSpec(
            seed=args.seed, width_m=width_m, height_m=height_m, resolution_m=args.resolution_m
        )
    except ValueError as exc:
        sys.stderr.write(f"botlab world generate: {exc}\n")
        return 2
    out: Path = args.out or Path(f"floor-{args.seed}-{width_m:g}x{height_m:g}.yaml")
    if out.suffix not in (".yaml", ".yml"):
        sys.stderr.write(f"botlab world generate: --out must end in .yaml, got {out}\n")
        return 2
    floor = generate_floor(spec)
    pgm = write_floor(floor, out)
    sys.stdout.write(
        f"{out} (+ {pgm.name}): {width_m:g} m x {height_m:g} m, {floor.rooms} rooms, "
        f"{floor.doors} doors, {floor.free_area_m2:.0f} m2 free, start "
        f"({floor.start_xy_m[0]:.2f}, {floor.start_xy_m[1]:.2f})\n"
    )
    return 0
