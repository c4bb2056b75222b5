"""`botlab node slam`: the SLAM worker node on LCM.

Subscribes LIDAR (lidar_t), MBOT_ODOMETRY (pose2D_t) and MBOT_SYSTEM_RESET (mbot_slam_reset_t);
publishes SLAM_POSE (pose2D_t, one per processed scan), SLAM_MAP (occupancy_grid_t, MBot int8
log-odds, the whole known extent, about 1 Hz and less when large), SLAM_MAP_TILES (map_tiles_t,
the tiles that changed, 2 Hz), SLAM_TRAJECTORY (path2D_t, the keyframes' optimised poses after
a loop closure re-rendered the map), SLAM_STATUS (slam_status_t, 1 Hz) and, on DIAGNOSTICS
(diagnostic_t), poor matches, relocalisation and being lost (`server.slam.health`). Only the
newest scan is processed; older waiting ones are dropped and counted. Malformed packets (and
resets to a mode that does not exist) are dropped and counted by the bus.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import logging
import math
import time
from collections.abc import Callable
from pathlib import Path

from botlab import channels, codec
from botlab.bus import Bus
from botlab.clock import WALL, Clock
from botlab.codes import DiagnosticLevel
from botlab.messages import Diagnostic, SlamReset, SlamStatus
from botlab.nodes import add_time_options, node_clock, run_node
from botlab.types import LidarScan, OccupancyGrid, Pose2D
from server.slam import persist
from server.slam.cli import parse_params
from server.slam.config import PRESETS, SlamMode
from server.slam.health import SlamHealth
from server.slam.mapio import read_map
from server.slam.service import CODE_BY_MODE, MODE_BY_CODE, SlamService, StepOutput

log = logging.getLogger(__name__)

IDLE_WAIT_S = 0.025
"""Longest wait for a message between two steps, s. The bot's odometry (50 Hz) wakes the loop
sooner; without it the tiles, map and status (periods of 0.1 s and more) go out at most this
late. Each wake-up costs CPU on an idle robot (a 10 ms wait woke the loop 50 times a second
for nothing between odometry messages)."""

CRASH_LOOP_STARTS = 3
"""Starts in a row that resumed the checkpoint and ended within `STABLE_S`: the next start sets
the checkpoint aside (`PATH.crashloop`) and begins a new map, with an error alert (as a Nav2
lifecycle manager gives up on a node that keeps failing to come up): a crash loop is never the
steady state of SLAM, whatever its checkpoint holds."""
STABLE_S = 10.0
"""A SLAM node that ran this long came up well: its start no longer counts, s (the
supervisor's `restart_stable_s`)."""
ALERT_REPEAT_S = 2.0
"""The error about a checkpoint set aside goes out this often while the node is young, s (a
ground station whose bus is still opening hears a later one)."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--lcm-url", default=channels.DEFAULT_LCM_URL, help="LCM URL")
    add_time_options(parser)
    parser.add_argument(
        "--mode", choices=sorted(CODE_BY_MODE), default="full_slam", help="start mode"
    )
    parser.add_argument(
        "--method",
        choices=["graph", "rmhc"],
        default=None,
        help="graph: submaps, loop closure, pose graph (default); rmhc: the seed's CoreSLAM",
    )
    parser.add_argument(
        "--map", default=None, help="map YAML (ROS map_server) to localize on (localization_only)"
    )
    parser.add_argument(
        "--odom-origin",
        nargs=3,
        type=float,
        default=None,
        metavar=("X_M", "Y_M", "THETA_RAD"),
        help="map-frame pose of the odometry origin, e.g. the fake bot world's start pose "
        "(default: the map frame is the odometry frame)",
    )
    parser.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default="default",
        help="named settings: default (MAEBOT_NODE), or seed (the seed's BreezySLAM)",
    )
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="SlamConfig field, over the preset",
    )
    parser.add_argument("--duration", type=float, default=0.0, help="stop after s (0: never)")
    parser.add_argument(
        "--checkpoint",
        default=None,
        metavar="PATH",
        help="checkpoint file: resumed at start when it exists, written every "
        "--checkpoint-period-s and on stop (server.slam.persist)",
    )
    parser.add_argument(
        "--checkpoint-period-s", type=float, default=2.0, help="checkpoint period, s (2)"
    )


class SlamNode:
    """Glue between the bus and `SlamService`: decode, step, encode, publish.

    Args:
        bus: The bus it subscribes and publishes on.
        service: SLAM with the node's pacing.
        duration_s: Time (of `time_source`) after which `spin_once` says it is done, s (0: never).
    """

    def __init__(
        self,
        bus: Bus,
        service: SlamService,
        duration_s: float = 0.0,
        *,
        checkpoint: Path | None = None,
        checkpoint_period_s: float = 2.0,
        time_source: Clock = WALL,
    ) -> None:
        self.bus = bus
        self.time_source = time_source
        """The clock the node runs on: wall by default, the sim's under `--sim-time`."""
        self.service = service
        self.checkpoint_period_s = checkpoint_period_s
        self._writer: persist.CheckpointWriter | None = None
        self._last_checkpoint_s = self.time_source.now_s()
        self._starts: StartGuard | None = None
        self.set_aside: str | None = None
        """Why the checkpoint was set aside at start (an error alert), None if it was not."""
        self._alert_s = -math.inf
        if checkpoint is not None:
            self._starts = StartGuard(checkpoint)
            self.set_aside = resume(service, checkpoint, self._starts)
            self._writer = persist.CheckpointWriter(
                checkpoint, on_error=lambda exc: log.error("SLAM checkpoint not written: %s", exc)
            )
        self.health = SlamHealth()
        self.duration_s = duration_s
        self._started_s = self.time_source.now_s()
        bus.subscribe(channels.LIDAR, codec.SCAN, self._on_lidar)
        bus.subscribe(channels.MBOT_ODOMETRY, codec.POSE, self._on_odometry)
        bus.subscribe(channels.MBOT_SYSTEM_RESET, codec.SLAM_RESET, self._on_reset)
        bus.subscribe(channels.SLAM_INITIAL_POSE, codec.POSE, self._on_initial_pose)

    def _on_initial_pose(self, pose: Pose2D) -> None:
        if not self.service.on_initial_pose(pose):
            raise ValueError("SLAM_INITIAL_POSE not finite or beyond POSE_LIMIT_M")
        log.info("SLAM relocated at (%.3f, %.3f, %.3f), map kept", pose.x, pose.y, pose.theta)

    def _on_lidar(self, scan: LidarScan) -> None:
        self.service.on_scan(scan, self.time_source.now_s())

    def _on_odometry(self, pose: Pose2D) -> None:
        self.service.on_odometry(pose)

    def _on_reset(self, reset: SlamReset) -> None:
        mode = MODE_BY_CODE.get(reset.mode)
        grid: OccupancyGrid | None = None
        if mode == "localization_only":
            try:
                grid = read_map(reset.map_path)
            except (OSError, ValueError) as exc:
                log.error("localization map %r unreadable: %s", reset.map_path, exc)
        if self.service.on_reset(reset.mode, grid, reset.map_path, reset.retain_pose):
            log.info("SLAM reset: mode %s, map %r", mode, reset.map_path)
        else:
            log.warning("SLAM reset refused: mode %s, map %r", reset.mode.name, reset.map_path)

    def spin_once(self, timeout_s: float = IDLE_WAIT_S) -> bool:
        """Handle waiting messages (waiting up to `timeout_s` for one), step the service and
        publish what it gives.

        Returns:
            False once `duration_s` is over, else True.
        """
        self.bus.handle_pending(timeout_s)
        now_s = self.time_source.now_s()
        out = self.service.step(now_s)
        self.publish(out)
        reports = self.health.update(self.service.slam.stats, now_s)
        young = now_s - self._started_s < STABLE_S
        if self.set_aside is not None and young and now_s - self._alert_s >= ALERT_REPEAT_S:
            self._alert_s = now_s
            reports.append(
                Diagnostic("slam", "checkpoint", DiagnosticLevel.ERROR, self.set_aside, 1)
            )
        if self._starts is not None and not young:
            self._starts.stable()
            self._starts = None
        for report in reports:
            stamped = dataclasses.replace(report, t=self.service.slam.pose.t)
            self.bus.send(channels.DIAGNOSTICS, codec.DIAGNOSTIC, stamped)
        due = now_s - self._last_checkpoint_s >= self.checkpoint_period_s
        if self._writer is not None and due and (out.pose is not None or out.grid is not None):
            self._writer.submit(take_snapshot(self.service))
            self._last_checkpoint_s = now_s
        return not (self.duration_s > 0 and now_s - self._started_s >= self.duration_s)

    def publish(self, out: StepOutput) -> None:
        if out.pose is not None:
            self.bus.send(channels.SLAM_POSE, codec.POSE, out.pose)
        if out.tiles is not None:
            self.bus.send(channels.SLAM_MAP_TILES, codec.MAP_TILES, out.tiles)
        if out.trajectory is not None:
            self.bus.send(channels.SLAM_TRAJECTORY, codec.PATH, out.trajectory)
        if out.grid is not None:
            self.bus.send(channels.SLAM_MAP, codec.GRID, out.grid)
        if out.status is not None:
            mode, map_path = out.status
            status = SlamStatus(CODE_BY_MODE[mode], map_path, self.service.slam.pose.t)
            self.bus.send(channels.SLAM_STATUS, codec.SLAM_STATUS, status)

    def report(self) -> str:
        return f"SLAM counters: {self.service.counters_dict()}"

    def close(self) -> None:
        """The last checkpoint (nothing to send on the way out)."""
        if self._writer is not None:
            self._writer.close(final=take_snapshot(self.service))
            self._writer = None


def build_service(args: argparse.Namespace) -> SlamService:
    """The service from the command line (raises ValueError for bad parameters)."""
    config = PRESETS[args.preset].with_overrides(parse_params(args.param))
    if getattr(args, "method", None) is not None:
        config = config.with_overrides({"method": args.method})
    origin = Pose2D(*args.odom_origin) if args.odom_origin else None
    mode: SlamMode = args.mode
    if mode == "localization_only" and not args.map:
        raise ValueError("--mode localization_only needs --map")
    service = SlamService(config, mode=mode, odom_origin=origin)
    if args.map:
        service.load_map(read_map(args.map), args.map)
    return service


class StartGuard:
    """Counts the starts in a row that resumed a checkpoint and did not run `STABLE_S`, in a
    file beside it (`PATH.starts`): a process that crashes at start-up leaves its count up."""

    def __init__(self, checkpoint: Path) -> None:
        self.path = checkpoint.with_name(checkpoint.name + ".starts")

    def failed(self) -> int:
        """Starts in a row that did not come up well (0: none, or no file)."""
        try:
            return max(0, int(self.path.read_text().strip() or 0))
        except (OSError, ValueError):
            return 0

    def begin(self) -> None:
        """This start counts until `stable`."""
        try:
            self.path.write_text(f"{self.failed() + 1}\n")
        except OSError as exc:
            log.warning("SLAM start count not written: %s", exc)

    def stable(self) -> None:
        """The node came up well: the count is gone."""
        with contextlib.suppress(OSError):
            self.path.unlink()


def set_checkpoint_aside(path: Path, suffix: str) -> Path:
    """Move the checkpoint out of the way (`PATH.SUFFIX`, replacing an older one); kept for a
    look, never resumed."""
    aside = path.with_name(path.name + suffix)
    path.replace(aside)
    return aside


def resume(service: SlamService, path: Path, starts: StartGuard | None = None) -> str | None:
    """Resume the checkpoint at `path` if there is one and it holds up (`persist.check`).

    A damaged or implausible checkpoint is set aside as `PATH.damaged`; after
    `CRASH_LOOP_STARTS` starts in a row that resumed it and crashed (counted by `starts`), it is
    set aside as `PATH.crashloop`. Either way SLAM starts a new map.

    Returns:
        What was set aside and why (for an error alert), None when nothing was.
    """
    if not path.exists():
        if starts is not None:
            starts.stable()
        return None
    if starts is not None and starts.failed() >= CRASH_LOOP_STARTS:
        aside = set_checkpoint_aside(path, ".crashloop")
        starts.stable()
        why = (
            f"SLAM crashed {CRASH_LOOP_STARTS} times in a row at start-up resuming its "
            f"checkpoint: started a new map; the old checkpoint is kept as {aside}"
        )
        log.error("%s", why)
        return why
    try:
        snap = persist.read(path)
        persist.check(snap)
        if starts is not None:
            starts.begin()
        persist.restore(service.slam, snap)
    except ValueError as exc:
        aside = set_checkpoint_aside(path, ".damaged")
        if starts is not None:
            starts.stable()
        why = f"SLAM checkpoint unusable ({exc}): started a new map; it is kept as {aside}"
        log.error("%s", why)
        return why
    service.map_path = snap.map_path
    service.map_replaced()
    log.info(
        "SLAM resumed %s: mode %s, %d known cells, pose (%.3f, %.3f, %.3f)",
        path,
        snap.mode,
        snap.known_cells(),
        snap.pose.x,
        snap.pose.y,
        snap.pose.theta,
    )
    return None


def take_snapshot(service: SlamService) -> persist.SlamSnapshot:
    return persist.snapshot(
        service.slam, mode=service.slam.mode, map_path=service.map_path, now_s=time.time()
    )


def build_node(args: argparse.Namespace) -> Callable[[Bus], SlamNode]:
    """What builds this node on a bus from its command line (for `run` and node groups)."""

    def build(bus: Bus) -> SlamNode:
        node = SlamNode(
            bus,
            build_service(args),
            duration_s=args.duration,
            checkpoint=Path(args.checkpoint) if args.checkpoint else None,
            checkpoint_period_s=args.checkpoint_period_s,
            time_source=node_clock(args, bus),
        )
        log.info("SLAM in mode %s", node.service.slam.mode)
        return node

    return build


def run(args: argparse.Namespace) -> int:
    return run_node("slam", args.lcm_url, build_node(args))
