"""`botlab node planner`: C-space + A* on the SLAM map, answering PATH_REQUEST.

Subscribes SLAM_MAP (occupancy_grid_t), SLAM_POSE (pose2D_t), MBOT_ODOMETRY (pose2D_t: carries
the last SLAM pose forward when SLAM_POSE is silent for `--pose-timeout-s`) and PATH_REQUEST
(planner_request_t; a non-finite goal cancels). Publishes CONTROLLER_PATH (path2D_t: the robot's
pose, waypoints, the goal with its heading; empty = stop) and PLANNER_STATUS (planner_status_t)
after every plan, replan or failure. The rules live in `server.planning.session`.
planner_request_t.require_plan is not consulted: every request is answered with a plan.
Stamps go through `botlab.clock.BotClock`: a pose or map stamped far off the bot's clock (the
year 2100) is dropped and counted, a bot restart is followed, and outputs carry bot time.
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
from dataclasses import dataclass, field, replace

import numpy as np

from botlab import codec
from botlab.bus import Bus
from botlab.channels import (
    CONTROLLER_PATH,
    DEFAULT_LCM_URL,
    MBOT_ODOMETRY,
    PATH_REQUEST,
    PLANNER_STATUS,
    SLAM_MAP,
    SLAM_POSE,
)
from botlab.clock import BotClock
from botlab.codec import grid_from_lcm, pose_from_lcm
from botlab.messages import Path2D
from botlab.nodes import stop_on_signals
from botlab.types import OccupancyGrid, Pose2D
from lcmtypes import occupancy_grid_t, planner_request_t, pose2D_t
from server.planning.config import PlannerConfig
from server.planning.planner import plan_on_map
from server.planning.session import PlannerOutput, PlannerSession

log = logging.getLogger(__name__)


@dataclass
class PlannerNode:
    """Binds a `PlannerSession` to a bus: decode, step, encode, publish.

    PLANNER_STATUS.plan_time_ms is the search alone; the C-space of each map is timed apart
    (`cspace_ms`, logged).
    """

    bus: Bus
    session: PlannerSession = field(default_factory=PlannerSession)
    use_odometry: bool = True
    answers: int = 0
    """Answers published, each one CONTROLLER_PATH and one PLANNER_STATUS."""
    cspace_ms: float = 0.0
    clock: BotClock = field(default_factory=BotClock)
    """Pose and map stamps; the session sees them in the clock's local time."""
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        self.bus.subscribe(SLAM_MAP, occupancy_grid_t, self.on_map)
        self.bus.subscribe(SLAM_POSE, pose2D_t, self.on_slam_pose)
        if self.use_odometry:
            self.bus.subscribe(MBOT_ODOMETRY, pose2D_t, self.on_odometry)
        self.bus.subscribe(PATH_REQUEST, planner_request_t, self.on_request)

    def on_map(self, msg: occupancy_grid_t) -> None:
        grid = grid_from_lcm(msg)
        with self._lock:
            t_s = self.clock.observe(grid.t, time.monotonic())
            if t_s is None:
                return
            t0 = time.perf_counter()
            self.session.set_map(replace(grid, t=t_s))
            t1 = time.perf_counter()
            self.cspace_ms = (t1 - t0) * 1e3
            out = self.session.check_path(time.monotonic())
            self._publish(out, t1)

    def on_slam_pose(self, msg: pose2D_t) -> None:
        with self._lock:
            pose = self._local(pose_from_lcm(msg))
            if pose is not None:
                self.session.on_slam_pose(pose, time.monotonic())

    def on_odometry(self, msg: pose2D_t) -> None:
        with self._lock:
            pose = self._local(pose_from_lcm(msg))
            if pose is not None:
                self.session.on_odometry(pose, time.monotonic())

    def _local(self, pose: Pose2D) -> Pose2D | None:
        t_s = self.clock.observe(pose.t, time.monotonic())
        return None if t_s is None else replace(pose, t=t_s)

    def on_request(self, msg: planner_request_t) -> None:
        goal = pose_from_lcm(msg.goal)
        with self._lock:
            t0 = time.perf_counter()
            out = self.session.on_request(goal, time.monotonic())
            self._publish(out, t0)

    def _publish(self, out: PlannerOutput | None, t0: float) -> None:
        if out is None:
            return
        plan_ms = (time.perf_counter() - t0) * 1e3
        to_bot = self.clock.to_bot
        status = replace(out.status, plan_time_ms=plan_ms, t=to_bot(out.status.t))
        status = replace(status, goal=replace(status.goal, t=status.t))
        path = tuple(replace(p, t=to_bot(p.t)) for p in out.path)
        self.bus.publish(CONTROLLER_PATH, codec.PATH.to_lcm(Path2D(path, status.t)))
        self.bus.publish(PLANNER_STATUS, codec.PLANNER_STATUS.to_lcm(status))
        self.answers += 1
        log.info(
            "planner %s: %s (plan %.1f ms, last C-space %.1f ms)",
            status.result.name,
            status.message,
            plan_ms,
            self.cspace_ms,
        )


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of `botlab node planner`."""
    d = PlannerConfig()
    parser.add_argument("--lcm-url", default=DEFAULT_LCM_URL, help="LCM bus URL")
    parser.add_argument("--planner", default="astar", help="planner name (astar)")
    parser.add_argument(
        "--inflation-radius-m", type=float, default=d.inflation_radius_m, help="wall growth, m"
    )
    parser.add_argument(
        "--occupied-threshold", type=int, default=d.occupied_threshold, help="log-odds > this"
    )
    parser.add_argument(
        "--clearance-weight", type=float, default=d.clearance_weight, help="keep-away weight"
    )
    parser.add_argument(
        "--unknown-blocked", action="store_true", help="treat unknown cells as obstacles"
    )
    parser.add_argument(
        "--dynamic-thresholding", action="store_true", help="relax walls when no path"
    )
    parser.add_argument(
        "--pose-timeout-s", type=float, default=3.0, help="SLAM pose age before odometry, s"
    )
    parser.add_argument("--no-odometry", action="store_true", help="never fall back to odometry")


def warm_up(cfg: PlannerConfig) -> list[float]:
    """Load (or compile) the numba kernels on a tiny map, so the first real plan is fast.

    Returns:
        The lengths, m, of the two trial paths (jump point search, then A* with keep-away).
    """
    cells = np.full((12, 12), -127, dtype=np.int8)
    cells[6, 0:9] = 127
    grid = OccupancyGrid(cells, 0.0, 0.0, 0.05)
    lengths = []
    for weight in (0.0, 1.0):
        trial = replace(cfg, clearance_weight=weight, inflation_radius_m=0.05)
        result, _ = plan_on_map(grid, (0.1, 0.1), (0.1, 0.5), trial)
        lengths.append(result.length_m)
    return lengths


def run(args: argparse.Namespace) -> int:
    """Run the planner node until SIGINT/SIGTERM."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    cfg = PlannerConfig(
        inflation_radius_m=args.inflation_radius_m,
        occupied_threshold=args.occupied_threshold,
        clearance_weight=args.clearance_weight,
        unknown_as_free=not args.unknown_blocked,
        dynamic_thresholding=args.dynamic_thresholding,
    )
    session = PlannerSession(cfg=cfg, planner=args.planner, pose_timeout_s=args.pose_timeout_s)
    warm_up(cfg)
    bus = Bus(args.lcm_url)
    node = PlannerNode(bus, session, use_odometry=not args.no_odometry)
    log.info("planner node on %s (%s)", args.lcm_url, cfg)
    with stop_on_signals() as stop:
        while not stop.is_set():
            bus.handle(0.1)
    log.info(
        "planner node stopped; dropped %d messages, %d off the bot's clock",
        bus.dropped_total(),
        node.clock.dropped,
    )
    return 0
