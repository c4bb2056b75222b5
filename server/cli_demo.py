"""`botlab demo`: the fake bot (`botlab sim`, supervised as node `bot`) + the ground station.

Prints the dashboard URL and the 3D view URL, then serves until Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys

import pydantic

from bot.cli import sim_command
from server.cli_serve import announce, check_lcm, serve, settings_from_args, settings_problem
from server.cli_serve import configure as configure_serve
from server.core.config import RUN_DIR, NodeSpec, Settings


def configure(parser: argparse.ArgumentParser) -> None:
    configure_serve(parser)
    parser.add_argument(
        "--world",
        default="maze",
        help="world name or map YAML, e.g. from botlab world generate (default maze)",
    )
    parser.add_argument("--speed", type=float, default=1.0, help="sim speed factor (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="sim random seed (default 0)")


def world_argument(world: str) -> str:
    """A shipped world's name as is, a map YAML's path made absolute (the sim is a child process).

    Raises:
        WorldError: Neither a shipped name nor a file.
    """
    from bot.world import WORLD_NAMES, world_yaml_path

    return world if world in WORLD_NAMES else str(world_yaml_path(world).resolve())


SIM_POSE_NAME = "sim_pose.json"
"""The fake bot's pose file in the run folder (`bot.sim.saved_pose`)."""


def bot_node(args: argparse.Namespace, lcm_url: str) -> NodeSpec:
    """The fake bot as a supervised process on the server's bus; it keeps its true pose,
    odometry and clock in the run folder, and starts from them when they are there (a
    `--resume`d run, or the supervisor restarting it): the robot is where SLAM's checkpoint
    has it, not back at the world's start. With `--sim-time` it publishes SIM_CLOCK, the clock
    of the nodes and of the server."""
    world = world_argument(str(args.world))
    extra = ["--pose-file", f"{RUN_DIR}/{SIM_POSE_NAME}"]
    if getattr(args, "sim_time", False):
        extra.append("--publish-clock")  # the clock of the nodes and the server
    argv = sim_command(
        world=world, speed=args.speed, seed=args.seed, lcm_url=lcm_url, extra_args=extra
    )
    return NodeSpec(name="bot", command=argv)


def demo_settings(args: argparse.Namespace) -> Settings:
    base = settings_from_args(args)
    nodes = [bot_node(args, base.lcm_url), *base.nodes]
    return settings_from_args(args, nodes=nodes, supervise_nodes=True)


def run(args: argparse.Namespace) -> int:
    from bot.world import WorldError
    from server.app import with_token

    try:
        settings = with_token(demo_settings(args))
    except WorldError as exc:
        sys.stderr.write(f"botlab demo: {exc}\n")
        return 2
    except pydantic.ValidationError as exc:
        sys.stderr.write(f"botlab demo: {settings_problem(exc)}\n")
        return 2
    problem = check_lcm(settings.lcm_url)
    if problem is not None:
        sys.stderr.write(f"botlab demo: {problem}\n")
        return 2
    announce(settings, f"BotLab demo: fake bot in world {args.world!r} on {settings.lcm_url}")
    return serve(settings)
