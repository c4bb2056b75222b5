"""`botlab node NAME`: run one worker node (an LCM node) on its own, anywhere on the bus.

Each node lives in `server/<name>/node.py` and offers `configure(parser)` and `run(args) -> int`.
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
    sub = parser.add_subparsers(dest="node", required=True, metavar="NODE")
    for name, module_name in NODES.items():
        node_parser = sub.add_parser(name, help=f"the {name} node")
        importlib.import_module(module_name).configure(node_parser)


def run(args: argparse.Namespace) -> int:
    result: int = importlib.import_module(NODES[args.node]).run(args)
    return result
