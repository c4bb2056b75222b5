"""`botlab node planner`: C-space + A* on the SLAM map, answering PATH_REQUEST.

Subscribes SLAM_MAP_TILES (map_tiles_t: the map's changed tiles; the C-space follows them),
SLAM_MAP (occupancy_grid_t: the whole map, which fills in tiles not received yet, or is the map
when no tiles come), SLAM_POSE (pose2D_t), MBOT_ODOMETRY (pose2D_t: carries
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
from collections.abc import Callable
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
    SLAM_MAP_TILES,
    SLAM_POSE,
)
from botlab.clock import WALL, BotClock, Clock
from botlab.messages import MapTiles, Path2D, PlannerRequest
from botlab.nodes import add_time_options, node_clock, run_node
from botlab.types import OccupancyGrid, Pose2D
from server.planning.config import PRESETS, PlannerConfig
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
    time_source: Clock = WALL
    """The clock the node runs on: wall by default, the sim's under `--sim-time`."""
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        self.bus.subscribe(SLAM_MAP, codec.GRID, self.on_map)
        self.bus.subscribe(SLAM_MAP_TILES, codec.MAP_TILES, self.on_tiles)
        self.bus.subscribe(SLAM_POSE, codec.POSE, self.on_slam_pose)
        if self.use_odometry:
            self.bus.subscribe(MBOT_ODOMETRY, codec.POSE, self.on_odometry)
        self.bus.subscribe(PATH_REQUEST, codec.PLANNER_REQUEST, self.on_request)

    def on_map(self, grid: OccupancyGrid) -> None:
        with self._lock:
            t_s = self.clock.observe(grid.t, self.time_source.now_s())
            if t_s is None:
                return
            t0 = time.perf_counter()
            self.session.set_map(replace(grid, t=t_s), self.time_source.now_s())
            self._after_map(t0)

    def on_tiles(self, tiles: MapTiles) -> None:
        with self._lock:
            t_s = self.clock.observe(tiles.t, self.time_source.now_s())
            if t_s is None:
                return
            t0 = time.perf_counter()
            self.session.set_tiles(replace(tiles, t=t_s), self.time_source.now_s())
            self._after_map(t0)

    def _after_map(self, t0: float) -> None:
        t1 = time.perf_counter()
        self.cspace_ms = (t1 - t0) * 1e3
        out = self.session.check_path(self.time_source.now_s())
        self._publish(out, t1)

    def on_slam_pose(self, pose: Pose2D) -> None:
        with self._lock:
            local = self._local(pose)
            if local is not None:
                self.session.on_slam_pose(local, self.time_source.now_s())

    def on_odometry(self, pose: Pose2D) -> None:
        with self._lock:
            local = self._local(pose)
            if local is not None:
                self.session.on_odometry(local, self.time_source.now_s())

    def _local(self, pose: Pose2D) -> Pose2D | None:
        t_s = self.clock.observe(pose.t, self.time_source.now_s())
        return None if t_s is None else replace(pose, t=t_s)

    def on_request(self, request: PlannerRequest) -> None:
        with self._lock:
            t0 = time.perf_counter()
            out = self.session.on_request(request.goal, self.time_source.now_s())
            self._publish(out, t0)

    def _publish(self, out: PlannerOutput | None, t0: float) -> None:
        if out is None:
            return
        plan_ms = (time.perf_counter() - t0) * 1e3
        to_bot = self.clock.to_bot
        status = replace(out.status, plan_time_ms=plan_ms, t=to_bot(out.status.t))
        status = replace(status, goal=replace(status.goal, t=status.t))
        path = tuple(replace(p, t=to_bot(p.t)) for p in out.path)
        self.bus.send(CONTROLLER_PATH, codec.PATH, Path2D(path, status.t))
        self.bus.send(PLANNER_STATUS, codec.PLANNER_STATUS, status)
        self.answers += 1
        log.info(
            "planner %s: %s (plan %.1f ms, last C-space %.1f ms)",
            status.result.name,
            status.message,
            plan_ms,
            self.cspace_ms,
        )

    def spin_once(self) -> bool:
        """Handle what arrives within 0.1 s (the handlers answer)."""
        self.bus.handle(0.1)
        return True

    def report(self) -> str:
        return f"planner: {self.answers} answers, last C-space {self.cspace_ms:.1f} ms"

    def close(self) -> None:
        """Nothing to send on the way out."""


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of `botlab node planner` (settings not given come from the preset)."""
    parser.add_argument("--lcm-url", default=DEFAULT_LCM_URL, help="LCM bus URL")
    parser.add_argument("--planner", default="astar", help="planner name (astar)")
    add_time_options(parser)
    parser.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default="default",
        help="named settings: default, or seed (the seed's A*: every move costs 1)",
    )
    parser.add_argument("--inflation-radius-m", type=float, help="wall growth, m")
    parser.add_argument("--occupied-threshold", type=int, help="log-odds > this is a wall")
    parser.add_argument("--clearance-weight", type=float, help="keep-away weight")
    parser.add_argument(
        "--corner-cut-m", type=float, help="round the path's corners this far (0: off), m"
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


def config_from_args(args: argparse.Namespace) -> PlannerConfig:
    """The preset with the settings the command line gives."""
    given: dict[str, object] = {
        "inflation_radius_m": args.inflation_radius_m,
        "occupied_threshold": args.occupied_threshold,
        "clearance_weight": args.clearance_weight,
        "corner_cut_m": args.corner_cut_m,
        "unknown_as_free": False if args.unknown_blocked else None,
        "dynamic_thresholding": True if args.dynamic_thresholding else None,
    }
    changes = {k: v for k, v in given.items() if v is not None}
    return replace(PRESETS[args.preset], **changes)  # type: ignore[arg-type]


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


def build_node(args: argparse.Namespace) -> Callable[[Bus], PlannerNode]:
    """What builds this node on a bus from its command line (for `run` and node groups)."""

    def build(bus: Bus) -> PlannerNode:
        cfg = config_from_args(args)
        session = PlannerSession(cfg=cfg, planner=args.planner, pose_timeout_s=args.pose_timeout_s)
        warm_up(cfg)
        log.info("planner %s: %s", args.planner, cfg)
        return PlannerNode(
            bus, session, use_odometry=not args.no_odometry, time_source=node_clock(args, bus)
        )

    return build


def run(args: argparse.Namespace) -> int:
    """Run the planner node until SIGINT/SIGTERM."""
    return run_node("planner", args.lcm_url, build_node(args))
