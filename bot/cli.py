"""`botlab sim`: the simulated MaeBot on LCM.

    botlab sim --world maze --speed 1 --seed 0 --lcm-url udpm://239.255.76.67:7667?ttl=0

`--world` takes a shipped name (maze, yard, square, empty) or the path of any ROS map YAML.
`--speed K` runs K× faster than real time (0: as fast as possible); every utime is sim time,
starting at a fixed epoch-like offset (see `bot.node.SIM_EPOCH_S`).
"""

from __future__ import annotations

import argparse
import logging
import signal
import threading
from dataclasses import replace
from types import FrameType

from bot.sim.fakebot import SimConfig
from bot.world import WORLD_NAMES, WorldError
from botlab.channels import DEFAULT_LCM_URL

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--world",
        default="maze",
        help=f"shipped world ({', '.join(WORLD_NAMES)}) or path of a ROS map YAML (default maze)",
    )
    parser.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="times faster than real time; 0 = as fast as possible",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the sim's randomness")
    parser.add_argument(
        "--lcm-url", default=DEFAULT_LCM_URL, help=f"LCM URL (default {DEFAULT_LCM_URL})"
    )
    parser.add_argument(
        "--duration", type=float, default=None, help="stop after this many sim seconds"
    )
    parser.add_argument(
        "--no-lidar",
        action="store_true",
        help="do not simulate the LIDAR (faster, no LIDAR channel)",
    )
    parser.add_argument(
        "--watchdog",
        type=float,
        default=None,
        help="seconds without a command before the motors stop (default 0.5; 0 = never)",
    )


def run(args: argparse.Namespace) -> int:
    from bot.node import SimNode, SimNodeConfig

    sim = SimConfig(lidar_enabled=not args.no_lidar)
    if args.watchdog is not None:
        sim = replace(sim, onboard=replace(sim.onboard, watchdog_timeout_s=args.watchdog))
    config = SimNodeConfig(
        world=args.world,
        speed=args.speed,
        seed=args.seed,
        lcm_url=args.lcm_url,
        duration_s=args.duration,
        sim=sim,
    )
    try:
        node = SimNode(config)
    except (WorldError, RuntimeError) as exc:
        log.error("%s", exc)
        return 2
    stop = threading.Event()

    def on_signal(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    node.run(stop)
    return 0
