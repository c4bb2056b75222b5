"""`botlab node slam`: the SLAM worker node on LCM.

Subscribes LIDAR (lidar_t), MBOT_ODOMETRY (pose2D_t) and MBOT_SYSTEM_RESET (mbot_slam_reset_t);
publishes SLAM_POSE (pose2D_t, one per processed scan), SLAM_MAP (occupancy_grid_t, MBot int8
log-odds, about 1 Hz), SLAM_STATUS (slam_status_t, 1 Hz) and, on DIAGNOSTICS (diagnostic_t), poor
matches, relocalisation and being lost (`server.slam.health`). Only the newest scan is processed;
older waiting ones are dropped and counted. Malformed packets are dropped and counted by the bus.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import time

from botlab import channels, codec
from botlab.bus import Bus
from botlab.codec import grid_to_lcm, pose_from_lcm, pose_to_lcm, s_to_us, scan_from_lcm
from botlab.nodes import stop_on_signals
from botlab.types import OccupancyGrid, Pose2D
from lcmtypes import lidar_t, mbot_slam_reset_t, pose2D_t, slam_status_t
from server.slam.cli import parse_params
from server.slam.config import MAEBOT_NODE, SlamMode
from server.slam.health import SlamHealth
from server.slam.mapio import read_map
from server.slam.service import CODE_BY_MODE, MODE_BY_CODE, SlamService, StepOutput

log = logging.getLogger(__name__)

COUNTER_LOG_PERIOD_S = 10.0


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--lcm-url", default=channels.DEFAULT_LCM_URL, help="LCM URL")
    parser.add_argument(
        "--mode", choices=sorted(CODE_BY_MODE), default="full_slam", help="start mode"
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
        "--param", action="append", default=[], metavar="NAME=VALUE", help="SlamConfig field"
    )
    parser.add_argument("--duration", type=float, default=0.0, help="stop after s (0: never)")


class SlamNode:
    """Glue between the bus and `SlamService`: decode, step, encode, publish."""

    def __init__(self, bus: Bus, service: SlamService) -> None:
        self.bus = bus
        self.service = service
        self.health = SlamHealth()
        bus.subscribe(channels.LIDAR, lidar_t, self._on_lidar)
        bus.subscribe(channels.MBOT_ODOMETRY, pose2D_t, self._on_odometry)
        bus.subscribe(channels.MBOT_SYSTEM_RESET, mbot_slam_reset_t, self._on_reset)

    def _on_lidar(self, msg: lidar_t) -> None:
        self.service.on_scan(scan_from_lcm(msg), time.monotonic())

    def _on_odometry(self, msg: pose2D_t) -> None:
        self.service.on_odometry(pose_from_lcm(msg))

    def _on_reset(self, msg: mbot_slam_reset_t) -> None:
        mode = MODE_BY_CODE.get(int(msg.slam_mode))
        grid: OccupancyGrid | None = None
        path = str(msg.slam_map_location or "")
        if mode == "localization_only":
            try:
                grid = read_map(path)
            except (OSError, ValueError) as exc:
                log.error("localization map %r unreadable: %s", path, exc)
        if self.service.on_reset(int(msg.slam_mode), grid, path, bool(msg.retain_pose)):
            log.info("SLAM reset: mode %s, map %r", mode, path)
        else:
            log.warning("SLAM reset refused: mode %s, map %r", msg.slam_mode, path)

    def spin_once(self, timeout_s: float = 0.01) -> StepOutput:
        """Handle waiting messages, step the service and publish what it gives."""
        self.bus.handle_pending(timeout_s)
        now_s = time.monotonic()
        out = self.service.step(now_s)
        self.publish(out)
        for report in self.health.update(self.service.slam.stats, now_s):
            stamped = dataclasses.replace(report, t=self.service.slam.pose.t)
            self.bus.send(channels.DIAGNOSTICS, codec.DIAGNOSTIC, stamped)
        return out

    def publish(self, out: StepOutput) -> None:
        if out.pose is not None:
            self.bus.publish(channels.SLAM_POSE, pose_to_lcm(out.pose))
        if out.grid is not None:
            self.bus.publish(channels.SLAM_MAP, grid_to_lcm(out.grid))
        if out.status is not None:
            msg = slam_status_t()
            msg.utime = s_to_us(self.service.slam.pose.t)
            msg.slam_mode = CODE_BY_MODE[out.status[0]]
            msg.map_path = out.status[1]
            self.bus.publish(channels.SLAM_STATUS, msg)


def build_service(args: argparse.Namespace) -> SlamService:
    """The service from the command line (raises ValueError for bad parameters)."""
    config = MAEBOT_NODE.with_overrides(parse_params(args.param))
    origin = Pose2D(*args.odom_origin) if args.odom_origin else None
    mode: SlamMode = args.mode
    if mode == "localization_only" and not args.map:
        raise ValueError("--mode localization_only needs --map")
    service = SlamService(config, mode=mode, odom_origin=origin)
    if args.map:
        service.slam.reset(grid=read_map(args.map))
        service.map_path = args.map
    return service


def run(args: argparse.Namespace) -> int:
    try:
        service = build_service(args)
    except (OSError, ValueError) as exc:
        log.error("botlab node slam: %s", exc)
        return 2
    bus = Bus(args.lcm_url)
    node = SlamNode(bus, service)
    log.info("SLAM node on %s, mode %s", args.lcm_url, service.slam.mode)
    started = last_log = time.monotonic()
    try:
        with stop_on_signals() as stop:
            while not stop.is_set():
                node.spin_once(0.01)
                now = time.monotonic()
                if now - last_log >= COUNTER_LOG_PERIOD_S:
                    counters = service.counters_dict()
                    log.info("SLAM counters: %s, bus dropped %d", counters, bus.dropped_total())
                    last_log = now
                if args.duration and now - started >= args.duration:
                    break
    finally:
        bus.stop()
    return 0
