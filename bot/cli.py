"""`botlab sim`: the simulated MaeBot on LCM.

    botlab sim --world maze --speed 1 --seed 0 --lcm-url udpm://239.255.76.67:7667?ttl=0

`--world` takes a shipped name (maze, yard, square, empty) or the path of any ROS map YAML.
`--speed K` runs K× faster than real time (0: as fast as possible); every utime is sim time,
starting at a fixed epoch-like offset (see `bot.node.SIM_EPOCH_S`).

Importing this module loads neither the simulator nor LCM (the ground station builds the
command line of `botlab sim` with `sim_command`).
"""

from __future__ import annotations

import argparse
import subprocess
from collections.abc import Sequence
from dataclasses import replace

from bot.world import WORLD_NAMES
from botlab.channels import DEFAULT_LCM_URL
from botlab.cli import command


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
        "--publish-clock",
        action="store_true",
        help="publish SIM_CLOCK after every step, for nodes run with --sim-time",
    )
    parser.add_argument(
        "--pose-file",
        default=None,
        help="keep the true pose, odometry and clock in this JSON file (atomically, every "
        "0.5 s), and start from it when it holds a state of this world (botlab demo --resume)",
    )
    parser.add_argument(
        "--battery-v",
        type=float,
        default=None,
        help="the battery's resting voltage at the start, V (default 12.3; 3S pack: 12.6 full, "
        "9.0 empty), sent on MBOT_ANALOG_IN",
    )
    parser.add_argument(
        "--watchdog",
        type=float,
        default=None,
        help="seconds without a command before the motors stop (default 0.5; 0 = never)",
    )


def sim_command(
    *,
    world: str = "maze",
    speed: float = 1.0,
    seed: int = 0,
    lcm_url: str = DEFAULT_LCM_URL,
    extra_args: Sequence[str] = (),
) -> list[str]:
    """The argv of `botlab sim` with these settings (this interpreter)."""
    settings = ["--world", world, "--speed", str(speed), "--seed", str(seed)]
    return command("sim", *settings, "--lcm-url", lcm_url, *extra_args)


def run(args: argparse.Namespace) -> int:
    from bot.node import SimNode, SimNodeConfig
    from bot.sim.fakebot import SimConfig
    from botlab.bus import Bus
    from botlab.nodes import run_node

    sim = SimConfig(lidar_enabled=not args.no_lidar)
    if args.battery_v is not None:
        sim = replace(sim, battery=replace(sim.battery, start_v=args.battery_v))
    if args.watchdog is not None:
        sim = replace(sim, onboard=replace(sim.onboard, watchdog_timeout_s=args.watchdog))
    config = SimNodeConfig(
        world=args.world,
        speed=args.speed,
        seed=args.seed,
        lcm_url=args.lcm_url,
        duration_s=args.duration,
        publish_clock=args.publish_clock,
        sim=sim,
        pose_file=args.pose_file,
    )

    def build(bus: Bus) -> SimNode:
        return SimNode(config, bus)

    return run_node("sim", args.lcm_url, build, report_period_s=config.log_period_s)


def start_sim_process(
    *,
    world: str = "maze",
    speed: float = 1.0,
    seed: int = 0,
    lcm_url: str = DEFAULT_LCM_URL,
    extra_args: Sequence[str] = (),
    **popen_kwargs: object,
) -> subprocess.Popen[bytes]:
    """Start `botlab sim` as a child process (terminate() it to stop)."""
    argv = sim_command(world=world, speed=speed, seed=seed, lcm_url=lcm_url, extra_args=extra_args)
    return subprocess.Popen(argv, **popen_kwargs)  # type: ignore[call-overload, no-any-return]
