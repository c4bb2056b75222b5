"""`botlab node NAME [OPTIONS]`: run one worker node (an LCM node) on its own, anywhere on the bus.

Each node lives in `server/<name>/node.py` and offers `configure(parser)` and `run(args) -> int`.
Only the node asked for is imported (its options are parsed by its own parser), so the guidance
node does not carry the planner's or SLAM's compiled kernels.
"""

from __future__ import annotations

import argparse
import importlib

NODES: dict[str, str] = {
    "slam": "server.slam.node",
    "planner": "server.planning.node",
    "guidance": "server.guidance.node",
    "explorer": "server.exploration.node",
}


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("node", choices=NODES, metavar="NODE", help=f"one of {', '.join(NODES)}")
    parser.add_argument(
        "node_args",
        nargs=argparse.REMAINDER,
        metavar="...",
        help="the node's options (botlab node NODE --help lists them)",
    )


def node_parser(name: str) -> argparse.ArgumentParser:
    """The option parser of node `name` (imports that node's module only)."""
    module = importlib.import_module(NODES[name])
    parser = argparse.ArgumentParser(prog=f"botlab node {name}", description=module.__doc__)
    module.configure(parser)
    return parser


def run(args: argparse.Namespace) -> int:
    node_args = node_parser(args.node).parse_args(args.node_args)
    result: int = importlib.import_module(NODES[args.node]).run(node_args)
    return result
