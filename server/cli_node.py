"""`botlab node NAME [OPTIONS] [+ NAME [OPTIONS] ...]`: worker nodes (LCM nodes) on the bus.

Each node lives in `server/<name>/node.py` and offers `configure(parser)`, `build_node(args)`
and `run(args) -> int`. Only the nodes asked for are imported (each one's options are parsed by
its own parser), so the guidance node alone does not carry the planner's or SLAM's compiled
kernels.

Nodes joined by `+` share one process (`botlab node slam + planner --preset seed + guidance`):
each keeps its own bus, loop and options, as if it ran alone, but the libraries they load (numpy,
numba's LLVM, scipy) are loaded once instead of once per node. Any of them still runs alone,
on this machine or another.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Sequence

from botlab.nodes import NODE_JOIN, NodeRecipe, run_nodes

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
        help=f"the node's options (botlab node NODE --help lists them), then optionally "
        f"'{NODE_JOIN} NODE OPTIONS...' for each further node to run in this process",
    )


def node_parser(name: str) -> argparse.ArgumentParser:
    """The option parser of node `name` (imports that node's module only)."""
    module = importlib.import_module(NODES[name])
    parser = argparse.ArgumentParser(prog=f"botlab node {name}", description=module.__doc__)
    module.configure(parser)
    return parser


def split_nodes(first: str, rest: Sequence[str]) -> list[tuple[str, list[str]]]:
    """`first rest...` as (node name, its options) per node, split at `+`.

    Raises:
        SystemExit: (argparse's usage error) for an unknown or repeated node name or an empty
            part.
    """
    groups: list[tuple[str, list[str]]] = [(first, [])]
    expect_name = False
    for arg in rest:
        if expect_name:
            if arg not in NODES:
                _usage_error(f"after '{NODE_JOIN}': a node name ({', '.join(NODES)}), not {arg!r}")
            groups.append((arg, []))
            expect_name = False
        elif arg == NODE_JOIN:
            expect_name = True
        else:
            groups[-1][1].append(arg)
    if expect_name:
        _usage_error(f"a node name must follow '{NODE_JOIN}'")
    names = [name for name, _ in groups]
    if len(set(names)) != len(names):
        _usage_error(f"each node at most once in a process, got {' + '.join(names)}")
    return groups


def _usage_error(message: str) -> None:
    argparse.ArgumentParser(prog="botlab node").error(message)


def run(args: argparse.Namespace) -> int:
    groups = split_nodes(args.node, args.node_args)
    parsed = [(name, node_parser(name).parse_args(options)) for name, options in groups]
    if len(parsed) == 1:
        name, node_args = parsed[0]
        result: int = importlib.import_module(NODES[name]).run(node_args)
        return result
    recipes = [
        NodeRecipe(name, ns.lcm_url, importlib.import_module(NODES[name]).build_node(ns))
        for name, ns in parsed
    ]
    return run_nodes(recipes)
