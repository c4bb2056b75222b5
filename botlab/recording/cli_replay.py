"""`botlab replay LOG`: a log onto its own LCM bus with the original timing.

By default onto `udpm://239.255.76.67:7668?ttl=0`, never the robot's bus (LCM's default URL
or $BOTLAB_LCM_URL) unless `--allow-robot-bus` is given, and never the channels that command
the bot (MBOT_VEL_CMD, MOTION_CMD, ...: every "→ bot" channel), which are dropped and counted.
Watch it with `botlab serve --lcm-url udpm://239.255.76.67:7668?ttl=0 --no-nodes`.
"""

from __future__ import annotations

import argparse
import sys
import threading
from pathlib import Path

import numpy as np

from botlab.bus import Bus
from botlab.nodes import stop_on_signals
from botlab.recording.pacing import (
    DEFAULT_REPLAY_LCM_URL,
    ReplayConfig,
    is_robot_bus,
    robot_bus_urls,
)
from botlab.recording.player import Player, ReplayStats


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="an LCM event log")
    parser.add_argument("--speed", type=float, default=1.0, help="speed factor (0: max)")
    parser.add_argument("--start", type=float, default=0.0, help="start S s into the log")
    parser.add_argument("--loop", action="store_true", help="play again from --start, forever")
    parser.add_argument(
        "--lcm-url",
        default=DEFAULT_REPLAY_LCM_URL,
        help=f"where to publish (default {DEFAULT_REPLAY_LCM_URL})",
    )
    parser.add_argument(
        "--allow-robot-bus",
        action="store_true",
        help="allow publishing onto the robot's bus (commands to the bot are still dropped)",
    )
    parser.add_argument(
        "--no-prime",
        action="store_true",
        help="with --start, do not first publish the latest message of each channel",
    )


def summary(stats: ReplayStats) -> str:
    published = sum(stats.published.values())
    dropped = ", ".join(f"{c} {n}" for c, n in sorted(stats.dropped_commands.items()))
    text = f"published {published} messages; dropped commands to the bot: {dropped or 'none'}"
    if stats.lateness_s:
        p50, p95 = np.percentile(np.asarray(stats.lateness_s) * 1000.0, [50, 95])
        text += f"; lateness p50 {p50:.2f} ms, p95 {p95:.2f} ms"
    return text


def run(args: argparse.Namespace) -> int:
    if is_robot_bus(args.lcm_url, robot_bus_urls()) and not args.allow_robot_bus:
        sys.stderr.write(
            f"botlab replay: {args.lcm_url} is the robot's bus; pick another --lcm-url or "
            "pass --allow-robot-bus\n"
        )
        return 2
    try:
        config = ReplayConfig(
            speed=args.speed, start_s=args.start, loop=args.loop, prime=not args.no_prime
        )
        bus = Bus(args.lcm_url)
        player = Player(args.log, bus.publish_bytes, config)
    except (OSError, ValueError, RuntimeError) as exc:
        sys.stderr.write(f"botlab replay: {exc}\n")
        return 2
    sys.stdout.write(
        f"replaying {args.log} ({player.timeline.duration_s:.1f} s) at {args.speed}× "
        f"onto {args.lcm_url}\n"
    )
    sys.stdout.flush()
    outcome: dict[str, BaseException] = {}

    def play() -> None:
        try:
            player.run()
        except ValueError as exc:
            outcome["error"] = exc

    with stop_on_signals() as stop:
        thread = threading.Thread(target=play, name="replay", daemon=True)
        thread.start()
        while thread.is_alive() and not stop.wait(0.2):
            pass
        player.stop()
        thread.join()
    player.close()
    if "error" in outcome:
        sys.stderr.write(f"botlab replay: {outcome['error']}\n")
        return 2
    sys.stdout.write(summary(player.stats) + "\n")
    return 0
