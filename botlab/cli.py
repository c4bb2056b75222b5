"""`botlab`: the one command-line tool. Each subcommand lives with the code it runs.

A subcommand module offers `configure(parser)` and `run(args) -> int`; it is imported only
when its subcommand is used, so `botlab sim` never loads the server.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "sim": ("bot.cli", "run the simulated MaeBot (fake bot) on LCM"),
    "world": ("bot.world_cli", "generate an office floor (rooms, doors, loops) as a world"),
    "serve": ("server.cli_serve", "run the ground station (web dashboard, REST, node supervisor)"),
    "demo": ("server.cli_demo", "fake bot in the maze + ground station; prints the dashboard URL"),
    "health": (
        "server.cli_health",
        "exit 0 if the ground station answers, else 1 (a health check)",
    ),
    "node": ("server.cli_node", "run one worker node (slam, planner, guidance, explorer) on LCM"),
    "slam": ("server.slam.cli", "offline SLAM on recorded logs"),
    "eval": ("server.eval.cli", "accuracy of SLAM and odometry against ground truth"),
    "calibrate": ("bot.calibration.cli", "UMBmark odometry calibration (c_L, c_R, track)"),
    "record": ("botlab.recording.cli_record", "record the bus into an LCM event log"),
    "replay": ("botlab.recording.cli_replay", "play an LCM log onto its own bus, original timing"),
    "export": ("botlab.recording.cli_export", "an LCM log as MCAP for Foxglove"),
    "convert": ("server.cli_convert", ".dat / CARMEN / MCAP logs into LCM logs"),
}


def command(*args: str) -> list[str]:
    """The argv that runs `botlab ARGS...` with this interpreter, e.g. for a child process.

    `command("node", "slam", "--lcm-url", url)` is
    `[sys.executable, "-m", "botlab.cli", "node", "slam", "--lcm-url", url]`.
    """
    return [sys.executable, "-m", "botlab.cli", *args]


def build_parser(argv: Sequence[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="botlab", description=__doc__)
    parser.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    wanted = next((a for a in argv if a in SUBCOMMANDS), None)
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        sub_parser = sub.add_parser(name, help=help_text, description=help_text)
        if name == wanted:
            importlib.import_module(module_name).configure(sub_parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(argv).parse_args(argv)
    logging.basicConfig(
        level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    module_name = SUBCOMMANDS[args.command][0]
    try:
        result: int = importlib.import_module(module_name).run(args)
    except KeyboardInterrupt:  # Ctrl-C before a command's own handling: no traceback
        sys.stderr.write(f"botlab {args.command}: interrupted\n")
        return 130
    return result


if __name__ == "__main__":
    raise SystemExit(main())
