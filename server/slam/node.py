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
import dataclasses
import logging
import time
from collections.abc import Callable
from pathlib import Path

from botlab import channels, codec
from botlab.bus import Bus
from botlab.messages import SlamReset, SlamStatus
from botlab.nodes import run_node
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


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--lcm-url", default=channels.DEFAULT_LCM_URL, help="LCM URL")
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
        duration_s: Wall time after which `spin_once` says it is done, s (0: never).
    """

    def __init__(
        self,
        bus: Bus,
        service: SlamService,
        duration_s: float = 0.0,
        *,
        checkpoint: Path | None = None,
        checkpoint_period_s: float = 2.0,
    ) -> None:
        self.bus = bus
        self.service = service
        self.checkpoint_period_s = checkpoint_period_s
        self._writer: persist.CheckpointWriter | None = None
        self._last_checkpoint_s = time.monotonic()
        if checkpoint is not None:
            resume(service, checkpoint)
            self._writer = persist.CheckpointWriter(
                checkpoint, on_error=lambda exc: log.error("SLAM checkpoint not written: %s", exc)
            )
        self.health = SlamHealth()
        self.duration_s = duration_s
        self._started_s = time.monotonic()
        bus.subscribe(channels.LIDAR, codec.SCAN, self._on_lidar)
        bus.subscribe(channels.MBOT_ODOMETRY, codec.POSE, self._on_odometry)
        bus.subscribe(channels.MBOT_SYSTEM_RESET, codec.SLAM_RESET, self._on_reset)
        bus.subscribe(channels.SLAM_INITIAL_POSE, codec.POSE, self._on_initial_pose)

    def _on_initial_pose(self, pose: Pose2D) -> None:
        if not self.service.on_initial_pose(pose):
            raise ValueError("SLAM_INITIAL_POSE with a non-finite value")
        log.info("SLAM relocated at (%.3f, %.3f, %.3f), map kept", pose.x, pose.y, pose.theta)

    def _on_lidar(self, scan: LidarScan) -> None:
        self.service.on_scan(scan, time.monotonic())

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
        now_s = time.monotonic()
        out = self.service.step(now_s)
        self.publish(out)
        for report in self.health.update(self.service.slam.stats, now_s):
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


def resume(service: SlamService, path: Path) -> bool:
    """Resume the checkpoint at `path` if there is one (a damaged one is logged and kept
    aside as `PATH.damaged`, and SLAM starts afresh)."""
    if not path.exists():
        return False
    try:
        snap = persist.read(path)
        persist.restore(service.slam, snap)
    except ValueError as exc:
        log.error("SLAM checkpoint unusable, starting a new map: %s", exc)
        path.replace(path.with_name(path.name + ".damaged"))
        return False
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
    return True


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
        )
        log.info("SLAM in mode %s", node.service.slam.mode)
        return node

    return build


def run(args: argparse.Namespace) -> int:
    return run_node("slam", args.lcm_url, build_node(args))
