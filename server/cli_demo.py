"""`botlab demo`: the fake bot (`botlab sim`, supervised as node `bot`) + the ground station.

Prints the dashboard URL and the 3D view URL, then serves until Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys

from bot.cli import sim_command
from server.cli_serve import announce, check_lcm, serve, settings_from_args
from server.cli_serve import configure as configure_serve
from server.core.config import NodeSpec, Settings


def configure(parser: argparse.ArgumentParser) -> None:
    configure_serve(parser)
    parser.add_argument("--world", default="maze", help="world name or map YAML (default maze)")
    parser.add_argument("--speed", type=float, default=1.0, help="sim speed factor (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="sim random seed (default 0)")


def bot_node(args: argparse.Namespace, lcm_url: str) -> NodeSpec:
    """The fake bot as a supervised process on the server's bus."""
    argv = sim_command(world=str(args.world), speed=args.speed, seed=args.seed, lcm_url=lcm_url)
    return NodeSpec(name="bot", command=argv)


def demo_settings(args: argparse.Namespace) -> Settings:
    base = settings_from_args(args)
    nodes = [bot_node(args, base.lcm_url), *base.nodes]
    return settings_from_args(args, nodes=nodes, supervise_nodes=True)


def run(args: argparse.Namespace) -> int:
    from server.app import with_token

    settings = with_token(demo_settings(args))
    problem = check_lcm(settings.lcm_url)
    if problem is not None:
        sys.stderr.write(f"botlab demo: {problem}\n")
        return 2
    announce(settings, f"BotLab demo: fake bot in world {args.world!r} on {settings.lcm_url}")
    return serve(settings)
