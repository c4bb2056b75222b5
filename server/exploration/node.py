"""`botlab node explorer`: frontier exploration over LCM.

Idle until an EXPLORATION_CMD (exploration_cmd_t) START. Then it watches SLAM_MAP, SLAM_POSE,
PLANNER_STATUS and GUIDANCE_STATUS, sends PATH_REQUESTs (planner_request_t) for frontier goals
until no reachable frontier is left, then one for the start pose (if `return_home`), and
publishes EXPLORATION_STATUS (exploration_status_t, the MBot's states) and EXPLORATION_PROGRESS
(exploration_progress_t: known area, frontiers left, distance to the goal) at `--status-hz` from
the first command on. STOP (or a failure) publishes an empty CONTROLLER_PATH, which stops the
tracker, and a PATH_REQUEST with a NaN goal, which cancels the planner's goal.

Time is the bot's clock (SLAM_POSE / MBOT_ODOMETRY stamps, through `botlab.clock.BotClock`),
as in the guidance node: a bot restart is followed, a stamp far off the clock is dropped (a pose
so stamped too) and counted, and the mission's timers run on local time, which never jumps.
"""

from __future__ import annotations

import argparse
import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from botlab import codec
from botlab.bus import Bus
from botlab.channels import (
    CONTROLLER_PATH,
    DEFAULT_LCM_URL,
    EXPLORATION_CMD,
    EXPLORATION_PROGRESS,
    EXPLORATION_STATUS,
    GUIDANCE_STATUS,
    MBOT_ODOMETRY,
    PATH_REQUEST,
    PLANNER_STATUS,
    SLAM_MAP,
    SLAM_MAP_TILES,
    SLAM_POSE,
)
from botlab.clock import WALL, BotClock, Clock
from botlab.codes import ExplorationAction
from botlab.maptiles import MapFeed
from botlab.messages import (
    ExplorationCommand,
    ExplorationStatus,
    GuidanceStatus,
    MapTiles,
    Path2D,
    PlannerRequest,
    PlannerStatus,
)
from botlab.nodes import add_time_options, node_clock, run_node
from botlab.types import OccupancyGrid, Pose2D
from server.exploration.explore import (
    ExplorerCommand,
    ExplorerConfig,
    ExplorerInputs,
    ExplorerOutput,
    ExplorerState,
    GuidanceFeedback,
    Phase,
    PlannerFeedback,
    step,
)
from server.exploration.progress import exploration_progress
from server.planning.config import PlannerConfig

log = logging.getLogger(__name__)


@dataclass
class ExplorerNode:
    """The adapter: collect inputs, step the pure mission, publish requests and status."""

    bus: Bus
    cfg: ExplorerConfig = field(default_factory=ExplorerConfig)
    step_interval_s: float = 0.5
    status_hz: float = 1.0
    state: ExplorerState = field(default_factory=ExplorerState)
    clock: BotClock = field(default_factory=BotClock)
    time_source: Clock = WALL
    """The clock the node runs on: wall by default, the sim's under `--sim-time`."""
    requests: int = 0
    before_clock: int = 0
    """Stamps not taken because the node's clock had not started (`--sim-time`)."""
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _pose: Pose2D | None = None
    _grid: OccupancyGrid | None = None
    _grid_is_new: bool = False
    _map_feed: MapFeed = field(default_factory=MapFeed)
    _command: ExplorerCommand | None = None
    _planner: list[PlannerFeedback] = field(default_factory=list)
    _guidance: GuidanceFeedback | None = None
    _last_step_s: float = float("-inf")
    _last_status_s: float = float("-inf")
    _commanded: bool = False

    def __post_init__(self) -> None:
        self.bus.subscribe(EXPLORATION_CMD, codec.EXPLORATION_CMD, self.on_command)
        self.bus.subscribe(SLAM_POSE, codec.POSE, self.on_pose)
        self.bus.subscribe(MBOT_ODOMETRY, codec.POSE, self.on_odometry)
        self.bus.subscribe(SLAM_MAP, codec.GRID, self.on_map)
        self.bus.subscribe(SLAM_MAP_TILES, codec.MAP_TILES, self.on_tiles)
        self.bus.subscribe(PLANNER_STATUS, codec.PLANNER_STATUS, self.on_planner)
        self.bus.subscribe(GUIDANCE_STATUS, codec.GUIDANCE_STATUS, self.on_guidance)

    def on_command(self, cmd: ExplorationCommand) -> None:
        with self._lock:
            start = cmd.action is ExplorationAction.START
            self._command = ExplorerCommand(start, cmd.return_home)
            self._commanded = True
        self.tick(self.time_source.now_s(), force=True)

    def on_pose(self, pose: Pose2D) -> None:
        with self._lock:
            if not self.time_source.started:  # see `on_odometry`
                self.before_clock += 1
                return
            t_s = self.clock.observe(pose.t, self.time_source.now_s())
            if t_s is not None:
                self._pose = replace(pose, t=t_s)

    def on_odometry(self, pose: Pose2D) -> None:
        with self._lock:
            # a sim clock before its first stamp reads 0: a stamp paired with it would look
            # like 1.7e9 s of silence once the clock starts, and hold the steps until then
            if not self.time_source.started:
                self.before_clock += 1
                return
            self.clock.observe(pose.t, self.time_source.now_s())

    def on_map(self, grid: OccupancyGrid) -> None:
        """A whole map: while tiles come it only fills in tiles not received yet; alone (an
        MBot's SLAM), it is the map."""
        if grid.width == 0 or grid.height == 0:
            raise ValueError("SLAM_MAP with no cells")
        with self._lock:
            feed = self._map_feed
            if not feed.tiles_live(self.time_source.now_s()):
                feed.remember(grid)
                self._grid, self._grid_is_new = grid, True
            elif feed.on_grid(grid, self.time_source.now_s()).changed:
                self._take_mosaic()

    def on_tiles(self, tiles: MapTiles) -> None:
        """Changed tiles of SLAM's growing map (the mosaic keeps unknown cells beyond the
        known extent, so a frontier at its edge is one)."""
        with self._lock:
            if self._map_feed.on_tiles(tiles, self.time_source.now_s()).changed:
                self._take_mosaic()

    def _take_mosaic(self) -> None:
        g = self._map_feed.mosaic.grid()
        self._grid = OccupancyGrid(g.cells.copy(), g.origin_x_m, g.origin_y_m, g.cell_size_m, g.t)
        self._grid_is_new = True

    def on_planner(self, status: PlannerStatus) -> None:
        with self._lock:
            goal_xy = (status.goal.x, status.goal.y)
            length_m = status.path_length_m if status.num_waypoints > 0 else math.nan
            self._planner.append(PlannerFeedback(status.result, goal_xy, length_m))

    def on_guidance(self, status: GuidanceStatus) -> None:
        with self._lock:
            self._guidance = GuidanceFeedback(status.state, (status.goal.x, status.goal.y))

    def tick(self, wall_s: float, force: bool = False) -> ExplorerOutput | None:
        """Step the mission when something arrived or `step_interval_s` of bot time passed."""
        with self._lock:
            now_s = self.clock.now(wall_s)
            if now_s is None:
                now_s = 0.0
            fresh = self._command is not None or self._planner or self._grid_is_new
            if not (force or fresh) and now_s - self._last_step_s < self.step_interval_s:
                return None
            inputs = ExplorerInputs(
                pose=self._pose,
                grid=self._grid,
                grid_is_new=self._grid_is_new,
                command=self._command,
                planner=tuple(self._planner),
                guidance=self._guidance,
            )
            self._command, self._grid_is_new, self._guidance = None, False, None
            self._planner.clear()
            self._last_step_s = now_s
            before = self.state.phase
            self.state, out = step(self.state, inputs, self.cfg, now_s)
            self._publish(out, now_s, before)
            return out

    def _publish(self, out: ExplorerOutput, now_s: float, before: Phase) -> None:
        if out.note:
            log.info("explorer: %s", out.note)
        stamp_s = self.clock.to_bot(now_s)
        if out.stop:
            self.bus.send(CONTROLLER_PATH, codec.PATH, Path2D((), stamp_s))
            # and cancel the planner's goal, or its next replan (a path the map now blocks)
            # would set the robot going again
            self._request(Pose2D(math.nan, math.nan, math.nan), stamp_s)
        if out.request is not None:
            self._request(out.request, stamp_s)
            self.requests += 1
        changed = self.state.phase is not before
        if self._commanded and (changed or now_s - self._last_status_s >= 1.0 / self.status_hz):
            self.publish_status(now_s)

    def _request(self, goal: Pose2D, stamp_s: float) -> None:
        request = PlannerRequest(replace(goal, t=stamp_s), require_plan=True, t=stamp_s)
        self.bus.send(PATH_REQUEST, codec.PLANNER_REQUEST, request)

    def publish_status(self, now_s: float) -> None:
        self._last_status_s = now_s
        state, result = self.state.wire_status
        stamp_s = self.clock.to_bot(now_s)
        self.bus.send(
            EXPLORATION_STATUS, codec.EXPLORATION_STATUS, ExplorationStatus(state, result, stamp_s)
        )
        progress = exploration_progress(
            self.state, self._grid, self._pose, self.cfg.planner, now_s, stamp_s
        )
        self.bus.send(EXPLORATION_PROGRESS, codec.EXPLORATION_PROGRESS, progress)

    def spin_once(self) -> bool:
        """Handle what arrives within 0.05 s, then step if something is due."""
        self.bus.handle(0.05)
        self.tick(self.time_source.now_s())
        return True

    def report(self) -> str:
        return f"explorer {self.state.phase.name}: {self.requests} requests, {self.state.message}"

    def close(self) -> None:
        """Nothing to send on the way out (guidance stops the robot when it stops)."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--lcm-url", default=DEFAULT_LCM_URL, help="LCM URL (default %(default)s)")
    add_time_options(parser)
    parser.add_argument(
        "--status-hz", type=float, default=1.0, help="EXPLORATION_STATUS rate, bot-clock Hz"
    )
    d = PlannerConfig()
    parser.add_argument(
        "--inflation-radius-m",
        type=float,
        default=d.inflation_radius_m,
        help="wall growth, m (use the planner node's value)",
    )
    parser.add_argument(
        "--occupied-threshold",
        type=int,
        default=d.occupied_threshold,
        help="log-odds > this is a wall (use the planner node's value)",
    )


def build_node(args: argparse.Namespace) -> Callable[[Bus], ExplorerNode]:
    """What builds this node on a bus from its command line (for `run` and node groups)."""

    def build(bus: Bus) -> ExplorerNode:
        planner = PlannerConfig(
            inflation_radius_m=args.inflation_radius_m,
            occupied_threshold=args.occupied_threshold,
        )
        return ExplorerNode(
            bus,
            ExplorerConfig(planner=planner),
            status_hz=args.status_hz,
            time_source=node_clock(args, bus),
        )

    return build


def run(args: argparse.Namespace) -> int:
    return run_node("explorer", args.lcm_url, build_node(args))
